"""The one bounded regularized least-squares core of cross-mapping (DESIGN.md section 3).

For a basis ``A (3·n_markers, n_controls)`` and target displacements ``Y (n_frames, 3·n_markers)``
with NaN for unseen markers, the weights minimize the masked least squares plus ridge, linear (L1)
and temporal terms inside the bounds (:mod:`crossmap.solve.system` states the problem and its
KKT residual). A libigl-style precompute/solve pair: :func:`precompute` once per basis, then
:func:`solve_frames` (per frame, :mod:`~crossmap.solve.frames`) or :func:`solve_take` (the whole
take as one banded QP, :mod:`~crossmap.solve.take`), its temporal weight chosen by
:func:`choose_smoothing` (:mod:`~crossmap.solve.gcv`). :mod:`~crossmap.solve.prior` adds a Gaussian
prior over control combinations (learned from curves) as extra rows every frame sees.
"""

from crossmap.solve.frames import solve_frames
from crossmap.solve.gcv import choose_smoothing
from crossmap.solve.system import SolveError, Solution, SolverData, UnderdeterminedWarning, kkt_residual, precompute
from crossmap.solve.take import solve, solve_take

__all__ = ["SolveError", "UnderdeterminedWarning", "SolverData", "Solution", "precompute",
           "solve_frames", "solve_take", "solve", "choose_smoothing", "kkt_residual"]
