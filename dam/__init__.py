"""dam: Dominated Animeme Models for lip-sync, trained on crossmap's control curves.

The tree is the pipeline from speech to curves, each folder a stage::

    phones/      the phone set and viseme classes (arpabet), words to phones (lexicon: CMUdict,
                 a user lexicon, an offline guess), Alignment and its TextGrid files
    speech/      recordings to phones: audio, transcripts, the pocketsphinx aligner, batches
    corpus.py    a corpus folder read back: per take its curves, phones and capture
    model/       the DAM: dominance and animemes, the E-step's design and the takes' stack,
                 training (EM, modes), the fitted arrays, the estimator, model files
    synthesis/   new phones to curves: the prediction's set-up, the animeme graph and A*, synthesis
    baselines/   Cohen–Massaro, MMM and phone-mean (the floor), trained and used as the DAM is
    evaluate/    metrics, and the paper's comparison of the methods
    show/        plots, the demo and its page
    live/        speech as it arrives to curves as it goes: streaming phones, streaming synthesis with
                 bounded lookahead, outputs (file, OSC, Live Link, a page over a WebSocket), ``dam live``
    actor/       the virtual actor: test data with ground truth, deliberately not a DAM
    checks.py    the checks every estimator shares;  errors.py;  cli.py (the ``dam`` command; its
                 lip-sync subcommands train, synth, eval, compare in cli_lipsync.py)

``dam`` may import ``crossmap``; ``crossmap`` never imports ``dam``. Importing ``dam`` registers
its file format (TextGrid) in crossmap's registry; the estimators load on first use
(``dam.DAM``...), and their model files are readable by ``crossmap.load`` even before (entry
points, :mod:`dam.model.file`), so ``import dam`` stays light.

The estimators follow scikit-learn: ``DAM().fit(alignments, curves)`` (``X`` the phones, ``y``
the control curves they were spoken with), ``predict(alignment, fps)`` -> :class:`crossmap.Curves`.
"""

from dam.phones.alignment import Alignment, read_textgrid, write_textgrid

__version__ = "0.1.0"

#: name -> module of the lazily imported public API
_LAZY = {"DAM": "dam.model.dam", "CV_SELECTED": "dam.model.dam", "CohenMassaro": "dam.baselines.cohen_massaro",
         "MMM": "dam.baselines.mmm", "PhoneMean": "dam.baselines.phone_mean", "load_model": "dam.model.file",
         "save_model": "dam.model.file",
         "synthesize": "dam.synthesis.synth", "align": "dam.speech.aligner", "Aligner": "dam.speech.aligner",
         "Lexicon": "dam.phones.lexicon", "read_corpus": "dam.corpus", "write_corpus": "dam.actor.takes",
         "compare": "dam.evaluate.compare", "cross_validate": "dam.evaluate.compare", "score": "dam.evaluate.metrics",
         "plot_comparison": "dam.show.plots", "plot_modes": "dam.show.plots", "plot_dominance": "dam.show.plots",
         "examples": None, "actor": None}
__all__ = sorted(["Alignment", "read_textgrid", "write_textgrid", *_LAZY])


def __getattr__(name):
    if name in _LAZY:
        import importlib

        if _LAZY[name] is None:  # a submodule
            return importlib.import_module(f"dam.{name}")
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'dam' has no attribute {name!r}")
