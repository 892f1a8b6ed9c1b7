"""The Dominated Animeme Model (DESIGN.md section 4).

Maths first, then what wires it: :mod:`~dam.model.dominance` (animemes, dominance, the sparse
normalized concatenation), :mod:`~dam.model.design` (the E-step's design matrix, the σ Jacobian),
:mod:`~dam.model.stack` (training takes on one time line), :mod:`~dam.model.modes` (modes:
clustering, hard-EM scores, context statistics), :mod:`~dam.model.shrinkage` (the animemes' prior
toward their phone's mean, the frame weights), :mod:`~dam.model.selection` (the shrinkage, the prior
on σ and the modes chosen by cross-validation over takes), :mod:`~dam.model.train` (EM), then
:mod:`~dam.model.fitted` (the trained arrays), :mod:`~dam.model.dam` (the :class:`DAM`
estimator) and :mod:`~dam.model.file` (the model files of every lip-sync estimator, below them all).
"""
