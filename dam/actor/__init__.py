"""The virtual actor: a synthetic speech-capture corpus with known ground truth, deliberately not a DAM.

:mod:`~dam.actor.articulation` (per-phone articulatory targets with constraint strengths, window
coarticulation, critically damped dynamics, lip contact, styles, tremor) and
:mod:`~dam.actor.takes` (sentences to timed phones, curves and markers; corpus folders).
"""

from dam.actor.takes import load_sentences, render_take, write_corpus

__all__ = ["load_sentences", "render_take", "write_corpus"]
