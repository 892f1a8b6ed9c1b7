"""New phones to curves: :mod:`~dam.synthesis.request` (what every estimator's predict starts from:
frames, ranges, trained stand-ins for unseen phones), :mod:`~dam.synthesis.search` (the animeme
graph, A* and Viterbi) and :mod:`~dam.synthesis.synth` (modes chosen, then the concatenation)."""
