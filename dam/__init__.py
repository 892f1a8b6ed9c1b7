"""dam: Dominated Animeme Models for lip-sync, trained on crossmap's control curves.

``dam`` may import ``crossmap``; ``crossmap`` never imports ``dam``. Importing ``dam`` registers
its file formats (TextGrid) in crossmap's registry.
"""

from . import alignment  # noqa: F401  (registers the TextGrid format)

__version__ = "0.1.0"
