"""Choosing the temporal weight of the whole-take solve by generalized cross-validation."""

from __future__ import annotations

import numpy as np

from crossmap.maths.smoothing import minimize_log_grid
from crossmap.solve._banded import TakeSystem, hmatvec, temporal_diagonals
from crossmap.solve.system import SolveError, SolverData, _frames, _nonneg, _targets, _yy

__all__ = ["choose_smoothing"]


# -- choosing the temporal weight ----------------------------------------------------------------
def choose_smoothing(data: SolverData, Y, *, ratio: float = 0.0, max_frames: int | None = None,
                     n_windows: int = 4, n_probes: int = 8, seed: int = 0) -> tuple[float, float]:
    """Temporal weights ``(μ1, μ2) = (ratio·μ2, μ2)`` by generalized cross-validation.

    GCV(μ2) = N·RSS / (N − tr S)² for the unconstrained whole-take smoother ``S`` (the map from
    the observed coordinates to their fit), ``N`` the number of observed coordinates. It is
    evaluated on ``n_windows`` evenly spaced windows of the take totalling ``max_frames`` frames
    (default: about 1.5e8 flops per evaluation, at most 2000 frames), each
    window its own banded system; ``tr S`` by Hutchinson's estimator with ``n_probes``
    Rademacher probes (fixed by ``seed``, the same for every μ2). The minimum is searched on a
    grid of 9 values over ten decades around the data's mean curvature per control, then refined
    (:func:`crossmap.maths.smoothing.minimize_log_grid`).

    Returns
    -------
    (mu1, mu2) : tuple of float
    """
    ratio = _nonneg("ratio", ratio)
    vis_all, _ = _targets(data, Y)
    T, K = len(vis_all), data.n_controls
    if max_frames is None:
        max_frames = int(min(2000, max(300, 1.5e8 / (4.0 * K ** 3))))
    if int(max_frames) < 3:
        raise SolveError(f"max_frames must be >= 3, got {max_frames}")
    n_windows = max(1, min(int(n_windows), T // 3))
    length = max(3, min(T, int(max_frames)) // n_windows)
    starts = np.linspace(0, T - length, n_windows).astype(int) if T > length else np.array([0])
    idx = np.concatenate([np.arange(s, min(T, s + length)) for s in starts])
    bounds_ = np.cumsum([0] + [min(T, s + length) - s for s in starts])
    fr = _frames(data, np.asarray(Y, dtype=np.float64).reshape(T, -1)[idx])
    c_data = fr.c + 0.5 * data.l1
    yy = _yy(data, fr)
    Cd = fr.H - data.l2 * np.eye(K)
    N = 3.0 * float((fr.vis * (data.marker_confidence > 0)).sum())
    probes = np.random.default_rng(seed).choice([-1.0, 1.0], size=(len(idx), K, n_probes))
    CdZ = np.matmul(Cd[fr.inv], probes)
    rhs = np.concatenate([fr.c, CdZ.transpose(0, 2, 1).reshape(len(idx), -1)], axis=1)

    def gcv(log_mu):
        mu2 = 10.0 ** log_mu
        L = np.concatenate([temporal_diagonals(b - a, ratio * mu2, mu2)
                            for a, b in zip(bounds_[:-1], bounds_[1:])], axis=1)
        x = TakeSystem(fr.H, fr.inv, fr.c, L).solve_columns(rhs)
        if x is None:
            return np.inf
        wv, X = x[:, :K], x[:, K:].reshape(len(idx), n_probes, K).transpose(0, 2, 1)
        rss = float(np.vdot(wv, hmatvec(Cd[fr.inv], wv)) - 2 * np.vdot(c_data, wv) + yy)
        trS = float(np.einsum("tkp,tkp->", probes, X)) / n_probes
        return N * max(rss, 0.0) / max(N - trS, 1.0) ** 2

    centre = np.log10(max(float(np.einsum("mii->", data.gram)) / K, np.finfo(float).tiny))
    mu2 = float(10.0 ** minimize_log_grid(gcv, centre + np.linspace(-7.0, 3.0, 9)))
    return ratio * mu2, mu2
