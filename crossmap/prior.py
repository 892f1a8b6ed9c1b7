"""A prior over control combinations, learned from control curves, for plausible solves.

A marker or landmark solve of an actor's face onto another character's controls is
ill-conditioned: the actor's shapes are not the character's, so the best fit mixes controls an
animator never would (a pressed and an open mouth at once) and swings along directions the
markers barely see. A Gaussian prior ``w ~ N(μ, Σ)`` over the controls, fitted to curves an
animator (or the virtual actor) made, turns the per-frame solve into a maximum a posteriori
estimate::

    min_w ‖A w − y‖² + λ (w − μ)ᵀ Σ⁻¹ (w − μ)          lo ≤ w ≤ hi

It is a quadratic term, so it joins the bounded least squares of :mod:`crossmap.solve` as
extra rows of the basis (``L`` with ``LᵀL = Σ⁻¹``, targets ``L μ``) that every frame sees; an
antagonist penalty ``w_i w_j`` would not be convex, while the prior's covariance carries which
controls go together and which do not. ``λ`` is the noise variance the data term leaves
(:func:`noise_variance`: the residual of the solve without the prior per degree of freedom),
so clean data is hardly pulled and a poor correspondence is pulled hard.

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
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources

import numpy as np

from .curves import Curves
from .errors import CrossmapError, CurvesError

__all__ = ["ControlPrior", "fit_prior", "default_prior", "prior_rows", "antagonist_rows", "noise_variance",
           "PRIOR_FORMAT", "ANTAGONISTS"]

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
    names : tuple of str, length n
    mean : (n,) float64
    cov : (n, n) float64, positive definite
    n_frames : int
        Frames it was fitted on.
    source : str
        What it was fitted on.
    """

    names: tuple
    mean: np.ndarray
    cov: np.ndarray
    n_frames: int
    source: str = ""

    def to_dict(self) -> dict:
        return {"format": PRIOR_FORMAT, "format_version": 1, "source": self.source, "n_frames": self.n_frames,
                "names": list(self.names), "mean": np.round(self.mean, 8).tolist(),
                "cov": np.round(self.cov, 10).tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "ControlPrior":
        if d.get("format") != PRIOR_FORMAT:
            raise CrossmapError(f"not a control prior (format {d.get('format')!r}, expected {PRIOR_FORMAT!r})")
        names = tuple(d["names"])
        mean, cov = np.asarray(d["mean"], dtype=np.float64), np.asarray(d["cov"], dtype=np.float64)
        if mean.shape != (len(names),) or cov.shape != (len(names), len(names)):
            raise CrossmapError(f"a prior over {len(names)} controls needs a mean of {len(names)} and a "
                                f"{len(names)}x{len(names)} covariance; got {mean.shape} and {cov.shape}")
        return cls(names, mean, cov, int(d.get("n_frames", 0)), str(d.get("source", "")))


def fit_prior(curves: Sequence[Curves], *, source: str = "") -> ControlPrior:
    """The mean and (Ledoit–Wolf shrunk) covariance of the frames of ``curves``.

    Curves with different controls are pooled on the names they all share. Controls that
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
    shared = [n for n in curves[0].names if all(n in c.names for c in curves[1:])]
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


def prior_rows(prior: ControlPrior, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Rows that add the prior to a least-squares solve over the controls ``names``.

    The prior's marginal over the controls both know, ``N(μ_s, Σ_s)``, as ``‖P w − p‖² =
    (w_s − μ_s)ᵀ Σ_s⁻¹ (w_s − μ_s)`` with ``P = L⁻¹`` for ``Σ_s = L Lᵀ`` (zero columns for the
    controls the prior does not know).

    Returns
    -------
    P : (m, len(names)) float64
    p : (m,) float64
        ``m`` is the number of controls both know (0: the prior says nothing here).
    """
    where = {n: i for i, n in enumerate(prior.names)}
    known = [k for k, n in enumerate(names) if n in where]
    P = np.zeros((len(known), len(names)))
    if not known:
        return P, np.zeros(0)
    idx = [where[names[k]] for k in known]
    Linv = np.linalg.inv(np.linalg.cholesky(prior.cov[np.ix_(idx, idx)]))
    P[:, known] = Linv
    return P, Linv @ prior.mean[idx]


def antagonist_rows(names: Sequence[str], pairs=ANTAGONISTS) -> np.ndarray:
    """Rows ``e_i + e_j`` (m, len(names)) for the antagonistic pairs among ``names``.

    ``‖R w‖² = Σ (w_i + w_j)²`` holds the product ``2 w_i w_j`` that penalizes both controls of
    a pair being high at once; the product alone is not convex (its Hessian has eigenvalues
    ±1), and ``w_i² + w_j²`` is the least that makes it so, a ridge on the pair's members.
    """
    where = {n: k for k, n in enumerate(names)}
    rows = [(where[a], where[b]) for a, b in pairs if a in where and b in where]
    R = np.zeros((len(rows), len(names)))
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
