"""dam: Dominated Animeme Models for lip-sync, trained on crossmap's control curves.

``dam`` may import ``crossmap``; ``crossmap`` never imports ``dam``. Importing ``dam`` registers
its file formats (TextGrid) in crossmap's registry; the lip-sync estimators load on first use
(``dam.DAM``...), which registers their model files, so ``import dam`` stays light.
"""

from . import alignment  # noqa: F401  (registers the TextGrid format)

__version__ = "0.1.0"

#: name -> module of the lazily imported public API
_LAZY = {"DAM": "model", "DamModel": "model", "load_model": "model", "save_model": "model",
         "CohenMassaro": "baselines", "MMM": "baselines", "PhoneMean": "phone_mean", "compare": "evaluate", "cross_validate": "evaluate",
         "score": "metrics", "synthesize": "synth", "fit_dam": "train"}
__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'dam' has no attribute {name!r}")
