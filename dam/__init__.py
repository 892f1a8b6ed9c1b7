"""dam: Dominated Animeme Models for lip-sync, trained on crossmap's control curves.

``dam`` may import ``crossmap``; ``crossmap`` never imports ``dam``.
"""

__version__ = "0.1.0"
