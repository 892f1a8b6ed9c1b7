"""A prior over control combinations, learned from control curves, for plausible solves.

A marker or landmark solve of an actor's face onto another character's controls is
ill-conditioned: the actor's shapes are not the character's, so the best fit mixes controls an
animator never would (a pressed and an open mouth at once) and swings along directions the
markers barely see. A Gaussian prior ``w ~ N(μ, Σ)`` over the controls, fitted to curves an
animator (or the virtual actor) made, turns the per-frame solve into a maximum a posteriori
estimate::

    min_w ‖A w − y‖² + λ (w − μ)ᵀ Σ⁻¹ (w − μ)          lo ≤ w ≤ hi

It is a quadratic term, so it joins the bounded least squares of :mod:`crossmap.solve` as
extra rows of the basis (``L`` with ``LᵀL = Σ⁻¹``, targets ``L μ``) that every frame sees
(:func:`with_prior`); an
antagonist penalty ``w_i w_j`` would not be convex, while the prior's covariance carries which
controls go together and which do not. ``λ`` is the noise variance the data term leaves
(:func:`noise_variance`: the residual of the solve without the prior per degree of freedom),
so clean data is hardly pulled and a poor correspondence is pulled hard. By default the prior acts
only along the directions the data determine less well than it does (:func:`determined_rows`): a
poor correspondence's motion along well-seen directions (the jaw opening, the mouth widening) is
kept, its implausible mixtures of controls are not.

Covariances are shrunk (Ledoit–Wolf, scikit-learn), and controls the curves never move are
left out of the prior (it says nothing about them). Curves are matched to a rig by name;
controls the prior does not know get no prior term.

The default prior (``crossmap/data/actor_prior.json``) is the virtual actor's: 100 takes of
its ground-truth curves written by ``tools/make_prior.py``. Pass your own curves
(``crossmap retarget ... --prior CURVES...``) for your character's style.
"""

from __future__ import annotations

import functools
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources

import numpy as np

from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError, CurvesError
from crossmap.solve.frames import solve_frames
from crossmap.solve.system import SolverData, UnderdeterminedWarning

__all__ = ["ControlPrior", "fit_prior", "default_prior", "prior_rows", "antagonist_rows", "noise_variance",
           "with_prior", "determined_rows", "emphasis_rows", "emphasized", "PRIOR_FORMAT", "ANTAGONISTS"]

PRIOR_FORMAT = "crossmap-prior"
#: Controls that work against each other (an open jaw and closed or pressed lips; spread and
#: rounded lips; lips parted and pressed): an animator never keys both high.
ANTAGONISTS = (("jawOpen", "mouthClose"), ("jawOpen", "mouthPress"), ("mouthSmile_L", "mouthPucker"),
               ("mouthSmile_R", "mouthPucker"), ("mouthFunnel", "mouthPress"), ("mouthUpperUp", "mouthPress"),
               ("mouthLowerDown", "mouthPress"), ("mouthStretch_L", "mouthPucker"), ("mouthStretch_R", "mouthPucker"))
#: controls whose standard deviation over the curves is below this never move there
_STILL = 1e-4


@dataclass(frozen=True, eq=False)
class ControlPrior:
    """A Gaussian over control weights.

    Attributes
    ----------
    controls : tuple of str, length n
        Control names.
    mean : (n,) float64
    cov : (n, n) float64, positive definite
    n_frames : int
        Frames it was fitted on.
    source : str
        What it was fitted on.
    """

    controls: tuple
    mean: np.ndarray
    cov: np.ndarray
    n_frames: int
    source: str = ""

    def to_dict(self) -> dict:
        return {"format": PRIOR_FORMAT, "format_version": 1, "source": self.source, "n_frames": self.n_frames,
                "controls": list(self.controls), "mean": np.round(self.mean, 8).tolist(),
                "cov": np.round(self.cov, 10).tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "ControlPrior":
        if d.get("format") != PRIOR_FORMAT:
            raise CrossmapError(f"not a control prior (format {d.get('format')!r}, expected {PRIOR_FORMAT!r})")
        controls = tuple(d["controls"])
        n = len(controls)
        mean, cov = np.asarray(d["mean"], dtype=np.float64), np.asarray(d["cov"], dtype=np.float64)
        if mean.shape != (n,) or cov.shape != (n, n):
            raise CrossmapError(f"a prior over {n} controls needs a mean of {n} and a "
                                f"{n}x{n} covariance; got {mean.shape} and {cov.shape}")
        return cls(controls, mean, cov, int(d.get("n_frames", 0)), str(d.get("source", "")))


def fit_prior(curves: Sequence[Curves], *, source: str = "") -> ControlPrior:
    """The mean and (Ledoit–Wolf shrunk) covariance of the frames of ``curves``.

    Curves with different controls are pooled on the controls they all share. Controls that
    never move (standard deviation below 1e-4) are left out.

    Raises
    ------
    CurvesError
        No curves, no shared control, fewer frames than 2, or no control that moves.
    """
    from sklearn.covariance import LedoitWolf

    curves = list(curves)
    if not curves:
        raise CurvesError("a prior needs at least one curves file")
    shared = [n for n in curves[0].controls if all(n in c.controls for c in curves[1:])]
    if not shared:
        raise CurvesError("the curves given for the prior share no control name")
    W = np.concatenate([c.select(shared).values for c in curves])
    if len(W) < 2:
        raise CurvesError(f"a prior needs at least 2 frames of curves, got {len(W)}")
    moving = W.std(axis=0) >= _STILL
    if not moving.any():
        raise CurvesError("no control moves in the curves given for the prior")
    W = W[:, moving]
    lw = LedoitWolf().fit(W)
    return ControlPrior(tuple(n for n, m in zip(shared, moving) if m), W.mean(axis=0), lw.covariance_, len(W),
                        source)


@functools.cache
def default_prior() -> ControlPrior:
    """The virtual actor's prior, shipped as package data."""
    text = resources.files("crossmap").joinpath("data/actor_prior.json").read_text(encoding="utf-8")
    return ControlPrior.from_dict(json.loads(text))


def prior_rows(prior: ControlPrior, controls: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Rows that add the prior to a least-squares solve over the ``controls``.

    The prior's marginal over the controls both know, ``N(μ_s, Σ_s)``, as ``‖P w − p‖² =
    (w_s − μ_s)ᵀ Σ_s⁻¹ (w_s − μ_s)`` with ``P = L⁻¹`` for ``Σ_s = L Lᵀ`` (zero columns for the
    controls the prior does not know).

    Returns
    -------
    P : (m, len(controls)) float64
    p : (m,) float64
        ``m`` is the number of controls both know (0: the prior says nothing here).
    """
    where = {n: i for i, n in enumerate(prior.controls)}
    known = [k for k, n in enumerate(controls) if n in where]
    P = np.zeros((len(known), len(controls)))
    if not known:
        return P, np.zeros(0)
    idx = [where[controls[k]] for k in known]
    Linv = np.linalg.inv(np.linalg.cholesky(prior.cov[np.ix_(idx, idx)]))
    P[:, known] = Linv
    return P, Linv @ prior.mean[idx]


def antagonist_rows(controls: Sequence[str], pairs=ANTAGONISTS) -> np.ndarray:
    """Rows ``e_i + e_j`` (m, len(controls)) for the antagonistic pairs among ``controls``.

    ``‖R w‖² = Σ (w_i + w_j)²`` holds the product ``2 w_i w_j`` that penalizes both controls of
    a pair being high at once; the product alone is not convex (its Hessian has eigenvalues
    ±1), and ``w_i² + w_j²`` is the least that makes it so, a ridge on the pair's members.
    """
    where = {n: k for k, n in enumerate(controls)}
    rows = [(where[a], where[b]) for a, b in pairs if a in where and b in where]
    R = np.zeros((len(rows), len(controls)))
    for r, (i, j) in enumerate(rows):
        R[r, [i, j]] = 1.0
    return R


def noise_variance(residuals: np.ndarray, n_controls: int) -> float:
    """The data term's noise variance per coordinate: the residual sum of squares of a solve
    without the prior over its degrees of freedom.

    Parameters
    ----------
    residuals : (n_frames, 3·n_markers) float
        ``A w − y`` of that solve, NaN where a marker was unseen.
    n_controls : int
        Controls solved per frame.
    """
    r = np.asarray(residuals, dtype=np.float64)
    seen = np.isfinite(r)
    dof = int(seen.sum()) - n_controls * int(seen.any(axis=1).sum())
    if dof <= 0:
        return float(np.nanmean(r ** 2)) if seen.any() else 0.0
    return float(np.nansum(r ** 2) / dof)


def determined_rows(P: np.ndarray, p: np.ndarray, A: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """A quadratic term's rows restricted to the directions the data determine less than ``limit`` times.

    Along a generalized eigenvector ``v`` of ``(AᵀA, PᵀP)`` (``vᵀ PᵀP v = 1``) the data's curvature is
    ``γ = vᵀ AᵀA v`` and the term's 1. Where ``γ ≥ limit`` the data settle the direction themselves (a
    jaw opening, a mouth widening the markers see well) and a prior would only damp the motion there;
    where ``γ < limit`` (the combinations the markers barely tell apart: an open jaw against closed
    lips) the term stays as it was. With ``V`` the kept eigenvectors, ``‖Vᵀ PᵀP (w − μ)‖²`` is the term
    on their span (``μ`` any solution of ``P μ = p``).

    Parameters
    ----------
    P : (m, K) float64
    p : (m,) float64
    A : (3·n_markers, K) float64
    limit : float
        The data curvature, in units of the term's, from which a direction is left to the data.

    Returns
    -------
    P : (m', K) float64
    p : (m',) float64
    """
    from scipy.linalg import eigh

    Q = P.T @ P
    # controls the term does not know have no curvature of it: a tiny ridge keeps the pencil definite
    # and sends them to gamma -> inf (left to the data, as they were)
    gamma, V = eigh(A.T @ A, Q + 1e-9 * max(np.trace(Q), 1.0) / len(Q) * np.eye(len(Q)))
    M = V[:, gamma < limit].T @ Q
    mu = np.linalg.lstsq(P, p, rcond=None)[0]
    return M, M @ mu


def emphasis_rows(pairs, n_markers: int) -> np.ndarray:
    """Rows that read differences of marker coordinates, each a whole marker's block of three rows
    (the difference, then two zero rows), so the solver sees or misses it as it does a marker.

    Parameters
    ----------
    pairs : sequence of (i, j, axis)
        Coordinate ``axis`` of marker ``i`` minus that of marker ``j``.
    n_markers : int

    Returns
    -------
    E : (3·len(pairs), 3·n_markers) float64
    """
    E = np.zeros((3 * len(pairs), 3 * n_markers))
    for b, (i, j, axis) in enumerate(pairs):
        E[3 * b, 3 * i + axis], E[3 * b, 3 * j + axis] = 1.0, -1.0
    return E


def emphasized(A: np.ndarray, Y: np.ndarray, E: np.ndarray, weight: float) -> tuple[np.ndarray, np.ndarray]:
    """``A`` and ``Y`` with the combinations ``E`` (:func:`emphasis_rows`) of the data added, ``weight``
    times one coordinate's: rows ``weight · E A``, targets ``weight · E y``, a block unseen (NaN) in
    the frames where a marker it reads is.

    Parameters
    ----------
    A : (3·n_markers, K) float64
    Y : (n_frames, 3·n_markers) float64, NaN where unseen
    E : (3·n_blocks, 3·n_markers) float64
    weight : float

    Returns
    -------
    A : (3·(n_markers + n_blocks), K) float64
    Y : (n_frames, 3·(n_markers + n_blocks)) float64
    """
    unseen = (np.isnan(Y).astype(np.float64) @ (E != 0).T > 0).reshape(len(Y), -1, 3).any(axis=2)
    Ye = np.nan_to_num(Y) @ E.T
    Ye[np.repeat(unseen, 3, axis=1)] = np.nan
    return np.vstack([A, weight * (E @ A)]), np.hstack([Y, weight * Ye])


def with_prior(data: SolverData, A: np.ndarray, Y: np.ndarray, terms, emphasis=None) -> tuple[np.ndarray, np.ndarray]:
    """The basis and targets of a solve with extra rows: terms every frame sees, and emphasized data.

    Each term ``(P, p, weight, relative)`` adds ``weight · σ² · ‖P w − p‖²``, where ``σ²`` is the noise
    variance the solve without them leaves (:func:`noise_variance` of :func:`solve_frames` on
    ``data``): clean data is hardly pulled, a poor correspondence hard. A ``relative`` that is not
    None keeps the term only along the directions whose data curvature is below ``relative`` times
    the term's (:func:`determined_rows`). ``emphasis`` ``(E, weight)`` first weights combinations of
    the data more (:func:`emphasized`): along them the data's curvature grows, so such a term leaves
    them to the data.

    Parameters
    ----------
    data : SolverData
        The solve without the terms (:func:`crossmap.solve.precompute` of ``A``).
    A : (3·n_markers, K) float64
    Y : (n_frames, 3·n_markers) float64, NaN where unseen
    terms : sequence of ((m, K) float64, (m,) float64, float, float or None)
    emphasis : ((3·n_blocks, 3·n_markers) float64, float), optional

    Returns
    -------
    A : (3·(n_markers + n_blocks) + m', K) float64
    Y : (n_frames, 3·(n_markers + n_blocks) + m') float64
        ``m'`` the terms' rows padded with zero rows to a multiple of 3 (whole markers).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderdeterminedWarning)
        w = solve_frames(data, Y).w
    var = noise_variance(w @ A.T - Y, A.shape[1])
    if emphasis is not None:
        A, Y = emphasized(A, Y, *emphasis)
    rows, targets = [], []
    for R, r, weight, relative in terms:
        if relative is not None:
            R, r = determined_rows(R, r, A, relative * weight * var)
        rows.append(np.sqrt(weight * var) * R)
        targets.append(np.sqrt(weight * var) * r)
    P, p = np.vstack(rows), np.concatenate(targets)
    pad = (-len(P)) % 3
    A = np.vstack([A, P, np.zeros((pad, A.shape[1]))])
    Y = np.hstack([Y, np.tile(np.concatenate([p, np.zeros(pad)]), (len(Y), 1))])
    return A, Y
