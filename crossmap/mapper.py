"""``CrossMapper``: captured markers or vertex tracks to a character's control curves.

One scikit-learn-style estimator wires the stages (:mod:`crossmap.displacements`,
:mod:`crossmap.correspond`, :mod:`crossmap.solve`) for three routes to the basis ``A``:

``"geometric"`` (``fit(capture)``)
    The capture's markers are embedded on the rig (labels → marker sites, ``v<index>`` → vertices,
    or closest points) and ``A`` is the rig's deltas there. When the capture shows the character's
    own face (``face="same"``: actor = character, or a mesh sequence registered on the rig) the
    rig-space head frame is fitted to the rig's head-rigid sites and displacements are taken from
    the rig's own neutral, so no capture frame has to be perfectly neutral. For an actor's face
    (``face="other"``) displacements are taken from the capture's neutral frame and mapped into the
    character's space by the similarity (Umeyama, with scale) between the actor's neutral and the
    character's sites, optionally with a scale of their own for the mouth (``region_scale``).
``"key-face"`` (``fit(keys_capture, keys)``)
    The paper's cross-mapping: a :class:`crossmap.io.keys.KeyFaces` file names the capture frames
    where the actor holds the neutral and each control's key face; column ``k`` of ``A`` is the
    actor's stabilized key-pose displacement, and the solve happens in the actor's space.
    Controls without a key face stay at their lower bound (a warning names them).
``"trained"`` (``fit(captures, curves)``)
    Vertex-to-control training from paired data (captures whose control values are known). A
    ridge regression from the stabilized displacements to the controls, its weight chosen by
    cross-validation over whole takes (scikit-learn ``RidgeCV``), predicts each frame's controls
    ``ŵ_t``; a frame that misses markers is predicted from those it has (the same regression on
    that subset, from the stored moments). The bounds and temporal terms then apply through the
    same solver with an identity basis whitened by the predictions' cross-validated error
    covariance ``Σ``: ``min Σ_t (w_t − ŵ_t)ᵀΣ⁻¹(w_t − ŵ_t) + temporal terms, lo ≤ w ≤ hi``, the
    maximum a posteriori estimate when the regression's errors are Gaussian with that covariance
    and the curves smooth. Why this and not a learned basis for the marker solve: the regression
    is the best linear predictor of the controls under the training data's distribution, which
    resolves directions the actor's markers barely see (``actor``'s 40 sites move by 0.25 mm per
    unit weight along one) and controls the training data always drives together; measured on
    the virtual actor (``benchmarks/crossmap_routes.py``: 80 training, 20 test takes), the
    forward model ``y = A w + c`` inverted by the marker solve errs 3.3x more (0.094 against
    0.028 weight RMSE), and 1.13x more even with the training curves as a Gaussian prior. The forward model is still learned (``basis_``, ``offset_``), for the marker
    residuals of the report.

In every route the capture is first brought into one fixed head frame by its head-rigid markers
(:func:`crossmap.displacements.stabilize_take`, with head poses smoothed over time), and the
regularization weights are relative: ``l2``, ``l1`` and ``smooth`` multiply the median over the
controls of the basis' squared column norm (trained route: one over the mean variance of the
regression's errors), so they do not depend on the units or the number of markers (``l1 = 0.01``
pulls a control towards its lower bound by about 0.005 of weight).
``smooth=None`` chooses the second-difference weight from the data (generalized cross-validation,
:func:`crossmap.solve.choose_smoothing`) and solves the whole take at once; ``smooth=0`` solves each
frame on its own.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from . import solve as S
from .capture import Capture
from .correspond import CorrespondenceWarning, correspond, region_scales, similarity_transform
from .curves import Curves
from .displacements import Stabilized, check_capture_units, fullest_frame, gather, head_rigid_columns, stabilize_take
from .prior import ControlPrior, antagonist_rows, default_prior, noise_variance, prior_rows
from .trackers import landmark_rig, rest_frame, tracker_of
from .errors import CaptureError, CrossmapError
from .io.keys import KeyFaces
from .rig import Rig
from .stabilize import head_rigid_markers

__all__ = ["CrossMapper", "Retarget", "ROUTES", "rig_fingerprint", "load_mapper", "MAPPER_VERSION"]

ROUTES = ("geometric", "key-face", "trained")
FACES = ("auto", "same", "other")
CORRESPONDENCE = ("auto", "labels", "vertices", "closest")
PRIORS = ("auto", "on", "off")

#: ``face="auto"`` takes the capture for the character's own face when, after the best similarity
#: of its head-rigid markers onto the rig's head-rigid sites (which no expression moves), their RMS
#: distance is below this fraction of the rig's diagonal: marker noise (0.2-0.5 mm) stays well
#: below it, while two different heads differ by 0.5-7 mm there (the authored characters).
SAME_FACE_TOLERANCE = 0.0025

#: A control whose deltas at the mapper's markers are below this fraction of the largest
#: control's (Frobenius norms over the markers) is not solved.
UNSEEN_CONTROL = 0.01


def _same_face(P, Q, rig) -> bool:
    """The head-rigid markers ``P`` (one frame, rig units) fit the rig's head-rigid sites ``Q``."""
    ok = np.isfinite(P).all(axis=1)
    if ok.sum() < 3:
        return False
    sim = similarity_transform(P[ok], Q[ok])
    rms = float(np.sqrt((np.linalg.norm(sim.apply(P[ok]) - Q[ok], axis=1) ** 2).mean()))
    return rms <= SAME_FACE_TOLERANCE * rig.diagonal


def rig_fingerprint(rig: Rig) -> str:
    """SHA-256 of what a fitted mapper depends on: the rig's names, ranges, units, V, F and B."""
    h = hashlib.sha256()
    h.update(json.dumps([list(rig.names), rig.ranges.tolist(), rig.units]).encode())
    for a in (rig.V, rig.F, rig.B):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class Retarget:
    """Everything one retarget computed, for the report and the command line.

    Attributes
    ----------
    curves : Curves
        The controls, on the rig's names.
    targets : (n_frames, n_markers, 3) float64
        What was fitted: stabilized displacements in the basis' space (rig units), NaN unseen.
    fitted : (n_frames, n_markers, 3) float64
        ``A w`` in the same space.
    base : (n_markers, 3) float64
        Positions displacements start from, to draw markers: the rig's sites (``space ==
        "character"``) or the actor's neutral (``"actor"``).
    labels : tuple of str
        The mapper's markers, in column order.
    space : {"character", "actor"}
    units : str
        Length unit of the arrays (the rig's).
    solution : crossmap.solve.Solution
        The solve (for the solved controls).
    smooth : float
        The relative second-difference weight used (0 in per-frame mode).
    stabilized : Stabilized
    unsolved : tuple of str
        Controls the route cannot solve (left at their lower bound).
    method : str
        How markers were put in correspondence (``labels``, ``vertices``, ``closest``, ``keys``,
        ``training``).
    """

    curves: Curves
    targets: np.ndarray
    fitted: np.ndarray
    base: np.ndarray
    labels: tuple
    space: str
    units: str
    solution: S.Solution
    smooth: float
    stabilized: Stabilized
    unsolved: tuple
    method: str

    @property
    def visible(self) -> np.ndarray:
        """(n_frames, n_markers) bool: the marker was seen (and used) in the frame."""
        return np.isfinite(self.targets[..., 0])

    @property
    def residuals(self) -> np.ndarray:
        """(n_frames, n_markers) distance between fitted and captured, rig units; NaN unseen."""
        return np.linalg.norm(self.fitted - self.targets, axis=-1)

    @property
    def frame_rms(self) -> np.ndarray:
        """(n_frames,) RMS residual over each frame's visible markers, rig units; NaN if none."""
        r = self.residuals
        n = np.isfinite(r).sum(axis=1)
        return np.where(n > 0, np.sqrt(np.nansum(r ** 2, axis=1) / np.maximum(n, 1)), np.nan)


class CrossMapper(BaseEstimator):
    """Retarget captures onto a rig's controls by one of three routes (see the module docstring).

    Parameters
    ----------
    rig : Rig
        The character: its controls, ranges and (geometric route) deltas and sites.
    route : {"geometric", "key-face", "trained"}
    l1, l2 : float >= 0
        Linear (L1) and ridge weights, relative to the basis' median squared column norm.
    smooth : float >= 0 or None
        Relative second-difference weight of the whole-take solve; None chooses it by generalized
        cross-validation; 0 solves frame by frame.
    neutral_frame : int, optional
        The frame showing the neutral (zero-weight) face. Geometric route: of the capture given to
        ``fit`` (``face="other"``; default its first frame with the most visible markers). In
        ``transform``, when given, displacements of every route are measured from this frame of
        the retargeted capture instead of from the neutral learned in ``fit`` (for markers put on
        again since the key-face or training session); trained route: also of each training take.
    correspondence : {"auto", "labels", "vertices", "closest"}
        Geometric route: how capture markers find the rig (:func:`crossmap.correspond.correspond`).
    face : {"auto", "same", "other"}
        Geometric route: the capture shows the character's own face, or an actor's; ``auto``
        decides by how well the head-rigid markers fit the rig's (``SAME_FACE_TOLERANCE``).
    region_scale : bool
        Geometric route, ``face="other"``: the mouth's markers (within one mouth width of its
        centre) get a scale of their own in the actor → character transfer.
    head_markers : sequence of str, optional
        Labels of the head-rigid markers; default: the markers embedded on the rig's head-rigid
        region (by label, as the geometric route embeds them).
    smooth_head : bool
        Smooth the head poses over time before stabilizing (:func:`crossmap.smoothing.smooth_poses`).
    alphas : sequence of float, optional
        Trained route: candidate ridge weights relative to the centred displacements' mean sum of
        squares per coordinate; default ``logspace(-7, 0, 15)``.
    cv : int >= 2
        Trained route: folds of whole takes (contiguous blocks of frames with one take).
    progress : bool
        Progress bars while solving long takes.
    prior : {"auto", "on", "off"} or ControlPrior
        Geometric route: a Gaussian prior over control combinations (:mod:`crossmap.prior`) in the
        solve. ``auto``: the virtual actor's default prior for landmark-tracker captures
        (:mod:`crossmap.trackers`), none for marker captures; ``on``: the default prior for any
        capture; a :class:`~crossmap.prior.ControlPrior`: that one.
    prior_weight : float >= 0
        Multiplies the prior's weight, the data term's estimated noise variance.
    antagonists : float >= 0
        Geometric route: weight (relative as ``prior_weight``) of ``(w_i + w_j)²`` over the
        antagonistic pairs of :data:`crossmap.prior.ANTAGONISTS` (0: none).
    """

    def __init__(self, *, rig=None, route="geometric", l1=0.0, l2=0.0, smooth=None, neutral_frame=None,
                 correspondence="auto", face="auto", region_scale=False, head_markers=None, smooth_head=True,
                 alphas=None, cv=5, progress=False, prior="auto", prior_weight=1.0, antagonists=0.0):
        self.rig = rig
        self.route = route
        self.l1 = l1
        self.l2 = l2
        self.smooth = smooth
        self.neutral_frame = neutral_frame
        self.correspondence = correspondence
        self.face = face
        self.region_scale = region_scale
        self.head_markers = head_markers
        self.smooth_head = smooth_head
        self.alphas = alphas
        self.cv = cv
        self.progress = progress
        self.prior = prior
        self.prior_weight = prior_weight
        self.antagonists = antagonists

    # -- parameters ---------------------------------------------------------------------------
    def _validate_params(self) -> None:
        if not isinstance(self.rig, Rig):
            raise CrossmapError(f"rig must be a crossmap.Rig, got {type(self.rig).__name__}")
        for name, allowed in (("route", ROUTES), ("face", FACES), ("correspondence", CORRESPONDENCE)):
            if getattr(self, name) not in allowed:
                raise CrossmapError(f"{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        for name in ("l1", "l2", "prior_weight", "antagonists"):
            _nonneg(name, getattr(self, name))
        if not (isinstance(self.prior, ControlPrior) or self.prior in PRIORS):
            raise CrossmapError(f"prior must be one of {', '.join(PRIORS)} or a crossmap.prior.ControlPrior, "
                                f"got {self.prior!r}")
        if self.smooth is not None:
            _nonneg("smooth", self.smooth)
        if self.neutral_frame is not None and (isinstance(self.neutral_frame, bool)
                                               or not isinstance(self.neutral_frame, (int, np.integer))
                                               or self.neutral_frame < 0):
            raise CrossmapError(f"neutral_frame must be a frame number >= 0, got {self.neutral_frame!r}")
        if isinstance(self.cv, bool) or not isinstance(self.cv, (int, np.integer)) or self.cv < 2:
            raise CrossmapError(f"cv must be a whole number >= 2, got {self.cv!r}")
        if self.alphas is not None:
            a = np.asarray(self.alphas, dtype=np.float64)
            if a.ndim != 1 or not len(a) or not (np.isfinite(a) & (a > 0)).all():
                raise CrossmapError("alphas must be a non-empty list of positive numbers")

    def _neutral_in(self, n_frames: int, what: str) -> int | None:
        if self.neutral_frame is not None and not self.neutral_frame < n_frames:
            raise CaptureError(f"neutral frame {self.neutral_frame} is past the end of {what} "
                               f"({n_frames} frames: 0 .. {n_frames - 1})")
        return None if self.neutral_frame is None else int(self.neutral_frame)

    # -- fitting ------------------------------------------------------------------------------
    def fit(self, X, y=None):
        """Learn the basis.

        Parameters
        ----------
        X : Capture, or sequence of Capture (trained route)
            Geometric: the capture to retarget (its neutral and markers). Key-face: the capture of
            the key faces. Trained: the training captures.
        y : None, KeyFaces, or sequence of Curves
            Key-face: where the key faces are held in ``X``. Trained: the known control curves of
            each capture, frame for frame.

        Returns
        -------
        self
        """
        self._validate_params()
        rig = self.rig
        for attr in list(vars(self)):
            if attr.endswith("_") and not attr.startswith("_"):
                delattr(self, attr)
        if self.route == "geometric":
            if not isinstance(X, Capture):
                raise CrossmapError(f"the geometric route fits a Capture, got {type(X).__name__}")
            self._fit_geometric(X)
        elif self.route == "key-face":
            if not isinstance(X, Capture) or not isinstance(y, KeyFaces):
                raise CrossmapError("the key-face route fits (keys capture, KeyFaces), got "
                                    f"({type(X).__name__}, {type(y).__name__})")
            self._fit_keys(X, y)
        else:
            self._fit_trained(X, y)
        self.names_ = tuple(rig.names)
        self.lo_, self.hi_ = rig.ranges[:, 0].copy(), rig.ranges[:, 1].copy()
        self.rig_fingerprint_ = rig_fingerprint(rig)
        if not hasattr(self, "scale_"):
            self.scale_ = float(np.median(np.einsum("ij,ij->j", self.basis_, self.basis_))) if self.solved_.size else 0.0
        if not self.scale_ > 0:
            raise CrossmapError("the basis is zero: no solved control moves any marker")
        return self

    def _rigid_columns(self, capture: Capture, labels) -> np.ndarray:
        """Positions within ``labels`` of the head-rigid markers (``head_markers`` or the rig's)."""
        return head_rigid_columns(capture, labels, rig=self.rig, head_markers=self.head_markers,
                                  method="vertices" if self.correspondence == "vertices" else "labels")

    def _fit_geometric(self, capture: Capture) -> None:
        rig, head, face = self.rig, self.head_markers, self.face
        neutral = self._neutral_in(capture.n_frames, "the capture")
        frame = int(np.argmax(capture.visible.sum(axis=1))) if neutral is None else neutral
        tracker = tracker_of(capture.labels)
        if tracker is not None:
            # video landmarks: the rig with sites named by them, the tracker's head-rigid landmarks,
            # displacements from a rest frame (every frame shows every landmark), never "same face"
            frame = rest_frame(capture) if neutral is None else neutral
            setup = landmark_rig(rig, capture, neutral=frame)
            rig, capture = setup.rig, capture.select(setup.labels)
            head = setup.head if head is None else head
            face = "other" if face == "auto" else face
        emb = correspond(capture, rig, method=self.correspondence, neutral=frame)
        labels = list(emb.labels)
        rigid = head_rigid_columns(capture, labels, head_markers=head) if head is not None else \
            np.flatnonzero(np.isin(emb.markers, head_rigid_markers(emb, rig)))
        if len(rigid) < 3:
            raise CaptureError(f"{len(rigid)} of the capture's markers sit on the rig's head-rigid region; "
                               "stabilization needs 3 (give head_markers)")
        sites = emb.neutral(rig)
        if face == "auto":
            face = "same" if emb.method != "closest" and _same_face(
                capture.points[frame, emb.markers[rigid]] * emb.unit_factor, sites[rigid], rig) else "other"
        keep = np.arange(len(labels))
        if face == "same":
            # the head frame is the rig's: rigid sites are where the head-rigid markers belong
            reference = neutral_ = sites
            rotation, scales = np.eye(3), np.ones(len(labels))
        else:
            X = capture.points[:, emb.markers] * emb.unit_factor
            stab = stabilize_take(X, rigid, frame=frame, smooth_head=self.smooth_head)
            reference, neutral_ = stab.reference, stab.X[frame]
            keep = np.flatnonzero(np.isfinite(neutral_[:, 0]))
            if len(keep) < len(labels):
                warnings.warn(f"markers missing from the neutral frame {frame} are left out: "
                              f"{', '.join(labels[i] for i in np.setdiff1d(np.arange(len(labels)), keep))}",
                              CorrespondenceWarning, stacklevel=3)
            sim = similarity_transform(neutral_[keep], sites[keep])
            rotation = sim.R
            scales = np.full(len(labels), sim.s)
            if self.region_scale:
                scales = region_scales(neutral_, sites, sim, {"mouth": self._mouth_markers(sites)})
        self.labels_ = tuple(labels[i] for i in keep)
        self.rigid_ = np.flatnonzero(np.isin(keep, rigid))
        self.reference_ = reference[keep]
        self.neutral_ = neutral_[keep]
        self.rotation_, self.scales_ = rotation, scales[keep]
        self.offset_ = np.zeros((len(keep), 3))
        self.basis_ = emb.basis(rig).reshape(len(labels), 3, -1)[keep].reshape(3 * len(keep), -1)
        self.solved_ = np.arange(rig.n_controls)
        self.base_ = sites[keep]
        self.space_, self.face_, self.method_ = "character", face, emb.method
        self.tracker_ = tracker or ""
        self._drop_unseen()
        self._fit_prior(tracker)

    def _fit_prior(self, tracker) -> None:
        """The prior's rows over the solved controls (:func:`crossmap.prior.prior_rows`) and the
        antagonistic pairs' (:func:`crossmap.prior.antagonist_rows`), if any."""
        prior = self.prior
        if isinstance(prior, str):
            prior = default_prior() if prior == "on" or (prior == "auto" and tracker) else None
        names = [self.rig.names[k] for k in self.solved_]
        if prior is not None:
            P, p = prior_rows(prior, names)
            if len(P):
                self.prior_P_, self.prior_p_ = P, p
        R = antagonist_rows(names)
        if self.antagonists > 0 and len(R):
            self.antagonist_R_ = R

    def _drop_unseen(self) -> None:
        """Controls that (almost) do not move the mapper's markers cannot be solved from them (a
        mouth capture says nothing about the brows): they stay at their lower bound."""
        norms = np.linalg.norm(self.basis_, axis=0)
        seen = norms >= UNSEEN_CONTROL * norms.max(initial=0.0)
        if not seen.all():
            warnings.warn("controls that move the captured markers by less than "
                          f"{UNSEEN_CONTROL:.0%} of the most moving one stay at their lower bound: "
                          + ", ".join(self.rig.names[k] for k in self.solved_[~seen]), stacklevel=4)
            self.solved_, self.basis_ = self.solved_[seen], self.basis_[:, seen]

    def _mouth_markers(self, sites) -> np.ndarray:
        corners = self.rig.V[self.rig.region("mouth_corners")[:2]]
        centre, width = corners.mean(axis=0), float(np.linalg.norm(corners[0] - corners[1]))
        return np.flatnonzero(np.linalg.norm(sites - centre, axis=1) <= width)

    def _fit_keys(self, capture: Capture, keys: KeyFaces) -> None:
        rig = self.rig
        keys.check(capture.n_frames, rig.names)
        if keys.fps is not None and abs(keys.fps - capture.fps) > 1e-6 * capture.fps:
            raise CaptureError(f"the key faces were written for {keys.fps:g} fps but the capture is at {capture.fps:g}")
        if not keys.controls:
            raise CrossmapError("the key-face file names no control")
        labels = list(capture.labels)
        rigid = self._rigid_columns(capture, labels)
        X = capture.points * _unit(capture, rig)
        n0, n1 = keys.neutral
        stab = stabilize_take(X, rigid, frame=keys.frame("neutral"), smooth_head=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a marker unseen in a whole hold
            neutral = np.nanmean(stab.X[n0:n1 + 1], axis=0)
            solved = np.array([k for k, name in enumerate(rig.names) if name in keys.controls], dtype=np.int64)
            poses = np.stack([np.nanmean(stab.X[a:b + 1], axis=0)
                              for a, b in (keys.controls[rig.names[k]] for k in solved)], axis=2)
        D = poses - neutral[:, :, None]                              # (n, 3, n_solved)
        keep = np.flatnonzero(np.isfinite(D).all(axis=(1, 2)))
        if len(keep) < len(labels):
            warnings.warn("markers unseen in the neutral or a key-face hold are left out: "
                          + ", ".join(labels[i] for i in np.setdiff1d(np.arange(len(labels)), keep)),
                          CorrespondenceWarning, stacklevel=3)
        unkeyed = [name for name in rig.names if name not in keys.controls]
        if unkeyed:
            warnings.warn(f"no key face for controls {', '.join(unkeyed)}: they stay at their lower bound",
                          stacklevel=3)
        self._set_actor_space(labels, keep, rigid, stab.reference, neutral, D[keep].reshape(3 * len(keep), -1),
                              np.zeros((len(keep), 3)), solved, "keys")

    def _set_actor_space(self, labels, keep, rigid, reference, neutral, basis, offset, solved, method) -> None:
        self.labels_ = tuple(labels[i] for i in keep)
        self.rigid_ = np.flatnonzero(np.isin(keep, rigid))
        if len(self.rigid_) < 3:
            raise CaptureError("fewer than 3 head-rigid markers are left; stabilization needs 3")
        self.reference_, self.neutral_ = reference[keep], neutral[keep]
        self.rotation_, self.scales_ = np.eye(3), np.ones(len(keep))
        self.offset_, self.basis_, self.solved_ = offset, basis, np.asarray(solved, dtype=np.int64)
        self.base_ = self.neutral_ + offset
        self.space_, self.face_, self.method_ = "actor", "other", method
        self._drop_unseen()

    def _fit_trained(self, captures, curves) -> None:
        from .training import check_pairs, fit_forward_model, fit_inverse_model

        rig = self.rig
        captures, curves = check_pairs(captures, curves, rig.names)
        labels = list(captures[0].labels)
        rigid = self._rigid_columns(captures[0], labels)
        X0 = captures[0].points * _unit(captures[0], rig)
        neutral = self._neutral_in(min(c.n_frames for c in captures), "a training capture")
        first = stabilize_take(X0, rigid, frame=fullest_frame(X0) if neutral is None else neutral,
                               smooth_head=self.smooth_head)
        reference = first.reference
        stacked, groups = [], []
        for i, cap in enumerate(captures):
            Xi = gather(cap, labels, rig.units, what="the first training capture")
            check_capture_units(Xi, reference, cap.units, rig.units)
            stacked.append(stabilize_take(Xi, rigid, reference=reference, smooth_head=self.smooth_head).X)
            groups.append(np.full(cap.n_frames, i))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            centre = np.nanmedian(np.concatenate(stacked), axis=0)
        base = [s - (centre if neutral is None else s[neutral]) for s in stacked]
        W = np.concatenate([c.select(rig.names).values for c in curves])
        model = fit_forward_model(W, np.concatenate(base), np.concatenate(groups), alphas=self.alphas, cv=self.cv)
        keep = np.flatnonzero(model.fitted_markers)
        lost = [labels[i] for i in np.flatnonzero(~model.fitted_markers)]
        if lost:
            warnings.warn(f"markers seen too rarely in training are left out: {', '.join(lost)}",
                          CorrespondenceWarning, stacklevel=3)
        if len(model.solved) < rig.n_controls:
            warnings.warn("controls that never vary in the training curves stay at their lower bound: "
                          + ", ".join(rig.names[k] for k in np.setdiff1d(np.arange(rig.n_controls), model.solved)),
                          stacklevel=3)
        n = len(keep)
        self._set_actor_space(labels, keep, rigid, reference, centre, model.coef[keep].reshape(3 * n, -1),
                              model.intercept[keep], model.solved, "training")
        self.forward_mse_ = model.cv_mse
        inverse = fit_inverse_model(np.concatenate(base)[:, keep], W[:, self.solved_], np.concatenate(groups),
                                    alphas=self.alphas, cv=self.cv)
        self.inv_mean_d_, self.inv_mean_w_ = inverse.mean_d, inverse.mean_w
        self.inv_sdd_, self.inv_sdw_, self.inv_alpha_ = inverse.sdd, inverse.sdw, inverse.alpha
        self.alpha_, self.cv_mse_ = inverse.alpha_rel, inverse.cv_mse
        # the solve weighs prediction errors by their cross-validated covariance: ‖L(w − ŵ)‖², LᵀL = Σ⁻¹
        self.whiten_ = np.linalg.inv(np.linalg.cholesky(inverse.residual_cov))
        # the identity basis' "column norm" is one over the prediction variance (the whitened
        # columns' norms also carry the correlations between controls, huge for controls the
        # training data always drives together)
        self.scale_ = float(1.0 / np.mean(np.diag(inverse.residual_cov)))

    # -- applying -----------------------------------------------------------------------------
    def _check_rig(self) -> None:
        check_is_fitted(self, "basis_")
        if not isinstance(self.rig, Rig):
            raise CrossmapError("the mapper has no rig; set one with set_params(rig=...) (load_mapper does)")
        if tuple(self.rig.names) != self.names_:
            raise CrossmapError(f"this mapper was fitted for a rig with controls {', '.join(self.names_)}; "
                                f"the rig given has {', '.join(self.rig.names)}")
        if rig_fingerprint(self.rig) != self.rig_fingerprint_:
            raise CrossmapError(f"this mapper was fitted for another rig (fingerprint {self.rig_fingerprint_[:12]}, "
                                f"the rig given has {rig_fingerprint(self.rig)[:12]}): same control names but "
                                "other shapes, ranges or units")

    def transform(self, X) -> Curves:
        """Retarget a capture: its control curves on the rig's names and ranges."""
        return self.retarget(X).curves

    def retarget(self, capture: Capture) -> Retarget:
        """Retarget a capture and keep what the report needs (see :class:`Retarget`)."""
        self._check_rig()
        self._validate_params()
        if not isinstance(capture, Capture):
            raise CrossmapError(f"transform needs a Capture, got {type(capture).__name__}")
        rig = self.rig
        if tracker_of(capture.labels):   # only the landmarks the mapper uses, without a warning about the rest
            used = set(self.labels_)
            capture = capture.select([label for label in capture.labels if label in used])
        X = gather(capture, self.labels_, rig.units)
        check_capture_units(X, self.reference_, capture.units, rig.units)
        neutral = self._neutral_in(capture.n_frames, "the capture")
        stab = stabilize_take(X, self.rigid_, reference=self.reference_, smooth_head=self.smooth_head)
        D = stab.X - (self.neutral_ if neutral is None else stab.X[neutral])
        Y = self.scales_[:, None] * (D @ self.rotation_.T) - self.offset_
        sol, smooth = self._solve(*self._system(Y, D))
        w = np.tile(self.lo_, (len(Y), 1))
        w[:, self.solved_] = sol.w
        fitted = (sol.w @ self.basis_.T).reshape(Y.shape)
        unsolved = tuple(self.names_[k] for k in np.setdiff1d(np.arange(len(self.names_)), self.solved_))
        return Retarget(Curves(w, self.names_, capture.fps, capture.start), Y, fitted, self.base_, self.labels_,
                        self.space_, rig.units, sol, smooth, stab, unsolved, self.method_)

    def _system(self, Y, D):
        """The basis and targets of the solve: the marker basis and ``Y``, or for the trained route
        the whitened identity and the whitened regression predictions from ``D`` (padded to whole
        3-row "markers"; a frame without markers has none, so the temporal terms fill it)."""
        if not hasattr(self, "whiten_"):
            return self.basis_, Y.reshape(len(Y), -1)
        from .training import InverseModel, predict_inverse

        model = InverseModel(self.inv_mean_d_, self.inv_mean_w_, self.inv_sdd_, self.inv_sdw_, self.inv_alpha_,
                             self.alpha_, np.empty(0), self.cv_mse_)
        K = self.whiten_.shape[0]
        pad = (-K) % 3
        targets = np.hstack([predict_inverse(model, D) @ self.whiten_.T, np.zeros((len(D), pad))])
        targets[np.isnan(targets[:, 0])] = np.nan
        return np.vstack([self.whiten_, np.zeros((pad, K))]), targets

    def _with_prior(self, data: S.SolverData, A, Y):
        """The basis and targets with the prior's and the antagonists' rows, weighted by the noise
        variance the solve without them leaves (:func:`crossmap.prior.noise_variance`) times
        ``prior_weight`` and ``antagonists``."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", S.UnderdeterminedWarning)
            w = S.solve_frames(data, Y).w
        var = noise_variance(w @ A.T - Y, A.shape[1])
        K = A.shape[1]
        P = [np.sqrt(self.prior_weight * var) * getattr(self, "prior_P_", np.zeros((0, K))),
             np.sqrt(self.antagonists * var) * getattr(self, "antagonist_R_", np.zeros((0, K)))]
        p = [np.sqrt(self.prior_weight * var) * getattr(self, "prior_p_", np.zeros(0)), np.zeros(len(P[1]))]
        P, p = np.vstack(P), np.concatenate(p)
        pad = (-len(P)) % 3
        A = np.vstack([A, P, np.zeros((pad, A.shape[1]))])
        Y = np.hstack([Y, np.tile(np.concatenate([p, np.zeros(pad)]), (len(Y), 1))])
        return A, Y

    def _solve(self, A, Y) -> tuple[S.Solution, float]:
        lo, hi = self.lo_[self.solved_], self.hi_[self.solved_]
        data = S.precompute(A, lo, hi, l2=self.l2 * self.scale_, l1=self.l1 * self.scale_)
        if hasattr(self, "prior_P_") or hasattr(self, "antagonist_R_"):
            A, Y = self._with_prior(data, A, Y)
            data = S.precompute(A, lo, hi, l2=self.l2 * self.scale_, l1=self.l1 * self.scale_)
        if self.smooth == 0 or len(Y) < 3:
            return S.solve_frames(data, Y, progress=self.progress), 0.0
        if self.smooth is None:
            mu1, mu2 = S.choose_smoothing(data, Y)
        else:
            mu1, mu2 = 0.0, float(self.smooth) * self.scale_
        return S.solve_take(data, Y, mu1=mu1, mu2=mu2, progress=self.progress), mu2 / self.scale_


def _nonneg(name, value) -> float:
    try:
        ok = not isinstance(value, bool) and np.isfinite(float(value)) and float(value) >= 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CrossmapError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def _unit(capture: Capture, rig: Rig) -> float:
    from .validation import convert_units

    return float(convert_units(1.0, capture.units, rig.units))


# the mapper file: registers the "mapper" NPZ kind
from .mapperfile import MAPPER_VERSION, load_mapper  # noqa: E402
