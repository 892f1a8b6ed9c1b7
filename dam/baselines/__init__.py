"""The paper's baselines, trained on the same data as the DAM and behind the same interface:
:mod:`~dam.baselines.cohen_massaro` (Cohen & Massaro 1993) and :mod:`~dam.baselines.mmm` (Ezzat,
Geiger & Poggio 2002), with what they share in :mod:`~dam.baselines.common`."""
