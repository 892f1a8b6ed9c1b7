"""Scoring lip-sync: :mod:`~dam.evaluate.metrics` (NRMSE, correlation, peak error, closure of
bilabials, on speech frames) and :mod:`~dam.evaluate.compare` (every method trained on the same
takes and scored on held-out ones; cross-validation over takes)."""
