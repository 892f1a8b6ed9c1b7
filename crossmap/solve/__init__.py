"""The one bounded regularized least-squares core of cross-mapping."""

from crossmap.solve.core import (SolveError, UnderdeterminedWarning, SolverData, Solution, precompute,
                                 solve_frames, solve_take, solve, choose_smoothing, kkt_residual)

__all__ = ["SolveError", "UnderdeterminedWarning", "SolverData", "Solution", "precompute",
           "solve_frames", "solve_take", "solve", "choose_smoothing", "kkt_residual"]
