"""The trained route: vertex-to-control training from paired data (captures whose controls are known).

A ridge regression from the stabilized displacements to the controls, its weight chosen by
cross-validation over whole takes (scikit-learn ``RidgeCV``, :mod:`crossmap.mapper.regression`),
predicts each frame's controls ``ŵ_t``; a frame that misses markers is predicted from those it
has (the same regression on that subset, from the stored moments). The bounds and temporal terms
then apply through the same solver with an identity basis whitened by the predictions'
cross-validated error covariance ``Σ``:
``min Σ_t (w_t − ŵ_t)ᵀΣ⁻¹(w_t − ŵ_t) + temporal terms, lo ≤ w ≤ hi``, the maximum a posteriori
estimate when the regression's errors are Gaussian with that covariance and the curves smooth.

Why this and not a learned basis for the marker solve: the regression is the best linear
predictor of the controls under the training data's distribution, which resolves directions the
actor's markers barely see (``actor``'s 40 sites move by 0.25 mm per unit weight along one) and
controls the training data always drives together; measured on the virtual actor
(``benchmarks/crossmap_routes.py``: 80 training, 20 test takes), the forward model
``y = A w + c`` inverted by the marker solve errs 3.3x more (0.094 against 0.028 weight RMSE),
and 1.13x more even with the training curves as a Gaussian prior. The forward model is still
learned (the basis and offset), for the marker residuals of the report.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from crossmap.errors import CorrespondenceWarning
from crossmap.headframe.take import stabilize_take
from crossmap.mapper.basis import Basis, actor_space
from crossmap.mapper.regression import (InverseModel, check_takes, fit_forward_model, fit_inverse_model,
                                        predict_inverse)
from crossmap.core.capture import fullest_frame
from crossmap.markers.labels import gather
from crossmap.markers.size import check_capture_size
from crossmap.validation import convert_units

__all__ = ["TrainedMap", "fit_trained", "trained_system"]


@dataclass(frozen=True, eq=False)
class TrainedMap:
    """What the trained route learns besides its :class:`~crossmap.mapper.basis.Basis`.

    Attributes
    ----------
    inverse : InverseModel
        Displacements -> controls.
    whiten : (n_solved, n_solved) float64
        ``L`` with ``LᵀL = Σ⁻¹``, ``Σ`` the covariance of the inverse model's cross-validated errors.
    scale : float
        The identity basis' "column norm": one over the mean prediction variance (the whitened
        columns' norms also carry the correlations between controls, huge for controls the
        training data always drives together).
    forward_mse : float
        Cross-validated mean squared error of the forward model (squared rig units).
    """

    inverse: InverseModel
    whiten: np.ndarray
    scale: float
    forward_mse: float


def fit_trained(captures, curves, rig, rigid, *, neutral: int | None = None, alphas=None, cv: int = 5,
                smooth_head: bool = True) -> tuple[Basis, TrainedMap]:
    """The trained route's basis and map from paired ``captures`` and ``curves``.

    ``rigid`` are the columns of the first capture's head-rigid markers; every capture is read by
    the first capture's labels. ``neutral``: the frame of each take displacements start from
    (default: the per-marker median over every take).
    """
    captures, curves = check_takes(captures, curves, rig.controls)
    labels = list(captures[0].labels)
    X0 = convert_units(captures[0].points, captures[0].units, rig.units)
    first = stabilize_take(X0, rigid, frame=fullest_frame(X0) if neutral is None else neutral,
                           smooth_head=smooth_head)
    reference = first.reference
    stacked, groups = [], []
    for i, cap in enumerate(captures):
        Xi = gather(cap, labels, rig.units, what="the first training capture")
        check_capture_size(Xi, reference, cap.units, rig.units)
        stacked.append(stabilize_take(Xi, rigid, reference=reference, smooth_head=smooth_head).X)
        groups.append(np.full(cap.n_frames, i))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        centre = np.nanmedian(np.concatenate(stacked), axis=0)
    base = np.concatenate([s - (centre if neutral is None else s[neutral]) for s in stacked])
    groups = np.concatenate(groups)
    W = np.concatenate([c.select(rig.controls).values for c in curves])
    model = fit_forward_model(W, base, groups, alphas=alphas, cv=cv)
    keep = np.flatnonzero(model.fitted_markers)
    lost = [labels[i] for i in np.flatnonzero(~model.fitted_markers)]
    if lost:
        warnings.warn(f"markers seen too rarely in training are left out: {', '.join(lost)}",
                      CorrespondenceWarning, stacklevel=3)
    if len(model.solved) < rig.n_controls:
        warnings.warn("controls that never vary in the training curves stay at their lower bound: "
                      + ", ".join(rig.controls[k] for k in np.setdiff1d(np.arange(rig.n_controls), model.solved)),
                      stacklevel=3)
    n = len(keep)
    basis = actor_space(labels, keep, rigid, reference, centre, model.coef[keep].reshape(3 * n, -1),
                        model.intercept[keep], model.solved, "training")
    inverse = fit_inverse_model(base[:, keep], W[:, basis.solved], groups, alphas=alphas, cv=cv)
    whiten = np.linalg.inv(np.linalg.cholesky(inverse.residual_cov))
    return basis, TrainedMap(inverse, whiten, float(1.0 / np.mean(np.diag(inverse.residual_cov))), model.cv_mse)


def trained_system(trained: TrainedMap, D) -> tuple[np.ndarray, np.ndarray]:
    """The basis and targets of the trained route's solve for displacements ``D (n_frames, n_markers, 3)``:
    the whitened identity and the whitened regression predictions (padded to whole 3-row
    "markers"; a frame without markers has none, so the temporal terms fill it)."""
    L = trained.whiten
    K = L.shape[0]
    pad = (-K) % 3
    targets = np.hstack([predict_inverse(trained.inverse, D) @ L.T, np.zeros((len(D), pad))])
    targets[np.isnan(targets[:, 0])] = np.nan
    return np.vstack([L, np.zeros((pad, K))]), targets
