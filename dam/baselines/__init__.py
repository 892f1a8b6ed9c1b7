"""The paper's baselines, trained on the same data as the DAM and behind the same interface:
:mod:`~dam.baselines.cohen_massaro` (Cohen & Massaro 1993) and :mod:`~dam.baselines.mmm` (Ezzat,
Geiger & Poggio 2002), with the floor every model must beat, :mod:`~dam.baselines.phone_mean`
(each frame its phone's mean), and what they share in :mod:`~dam.baselines.common`."""
