"""The virtual actor: a synthetic speech-capture corpus with known ground truth.

Test and demo data, not a lip-sync model: :mod:`~dam.actor.articulation` is an articulatory model
that is deliberately *not* a DAM (so comparisons with DAM are not circular), and
:mod:`~dam.actor.takes` renders sentences through it into captures, TextGrids and ground-truth
curves.
"""
