"""dam: Dominated Animeme Models for lip-sync, trained on crossmap's control curves.

``dam`` may import ``crossmap``; ``crossmap`` never imports ``dam``. Importing ``dam`` registers
its file formats (TextGrid) in crossmap's registry; the lip-sync estimators load on first use
(``dam.DAM``...), which registers their model files, so ``import dam`` stays light.
"""

from dam.phones import alignment  # noqa: F401  (registers the TextGrid format)

__version__ = "0.1.0"

#: name -> module of the lazily imported public API
_LAZY = {"DAM": "model.dam", "DamModel": "model.dam", "load_model": "model.dam", "save_model": "model.dam",
         "CohenMassaro": "baselines.common", "MMM": "baselines.common", "compare": "evaluate.compare",
         "cross_validate": "evaluate.compare", "score": "evaluate.metrics", "synthesize": "synthesis.synth",
         "fit_dam": "model.train"}
__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'dam' has no attribute {name!r}")
