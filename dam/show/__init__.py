"""Seeing it: :mod:`~dam.show.plots` (the paper's Figure 4, a phone's modes, a sentence's dominance),
:mod:`~dam.show.page` (the offline demo page) and :mod:`~dam.show.demo` (the pipeline ``make demo``
runs)."""
