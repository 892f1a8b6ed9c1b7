"""``CrossMapper``: captured markers or vertex tracks to a character's control curves.

One scikit-learn estimator over three routes to the basis ``A``, each in its own module:

``"geometric"`` (``fit(capture)``, :mod:`crossmap.mapper.geometric`)
    The rig's deltas at the captured markers' sites (labels, ``v<index>`` vertices or closest
    points), displacements mapped from the actor's face to the character's by a similarity.
``"key-face"`` (``fit(keys_capture, keys)``, :mod:`crossmap.mapper.keyface`)
    The paper's cross-mapping: the actor's key poses, named by a key-face file; the solve happens
    in the actor's space.
``"trained"`` (``fit(captures, curves)``, :mod:`crossmap.mapper.trained`)
    Vertex-to-control training from paired data: a ridge regression's predictions, solved with
    the bounds and temporal terms.

Every route yields a :class:`crossmap.mapper.basis.Basis`, applied to a take alike: the capture
is brought into the basis' head frame by its head-rigid markers
(:func:`crossmap.headframe.take.stabilize_take`, head poses smoothed over time), displacements
are taken from the neutral, mapped into the basis' space and solved by
:mod:`crossmap.solve`. The regularization weights are relative: ``l2``, ``l1`` and ``smooth``
multiply the median over the controls of the basis' squared column norm (trained route: one over
the mean variance of the regression's errors), so they do not depend on the units or the number
of markers (``l1 = 0.01`` pulls a control towards its lower bound by about 0.005 of weight).
``smooth=None`` chooses the second-difference weight from the data (generalized cross-validation,
:func:`crossmap.solve.choose_smoothing`) and solves the whole take at once; ``smooth=0`` solves
each frame on its own. The geometric route may add a Gaussian prior over control combinations to
the solve (:mod:`crossmap.solve.prior`), by default for video-tracker landmarks only.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted

from crossmap import solve as S
from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.core.rig import Rig
from crossmap.errors import CaptureError, CrossmapError
from crossmap.headframe.take import Stabilized, stabilize_take
from crossmap.io.keys import KeyFaces
from crossmap.mapper.basis import Basis, drop_unseen
from crossmap.mapper.geometric import fit_geometric, mouth_rows, mouth_sites
from crossmap.mapper.keyface import fit_key_faces
from crossmap.mapper.regression import InverseModel
from crossmap.mapper.trained import TrainedMap, fit_trained, trained_system
from crossmap.markers.correspond import METHODS, head_rigid_labels
from crossmap.markers.labels import gather
from crossmap.markers.size import check_capture_size
from crossmap.markers.trackers import tracker_of
from crossmap.solve.prior import ControlPrior, antagonist_rows, default_prior, prior_rows, with_prior
from crossmap.validation import check_params

__all__ = ["CrossMapper", "Retarget", "ROUTES", "rig_fingerprint"]

ROUTES = ("geometric", "key-face", "trained")
#: who knows a route's markers, in the warnings about markers a capture lacks
_KNOWER = {"geometric": "the rig", "key-face": "the key-face capture", "trained": "the mapper"}
FACES = ("auto", "same", "other")
PRIORS = ("auto", "on", "off")


def rig_fingerprint(rig: Rig) -> str:
    """SHA-256 of what a fitted mapper depends on: the rig's names, ranges, units, V, F and B."""
    h = hashlib.sha256()
    h.update(json.dumps([list(rig.controls), rig.ranges.tolist(), rig.units]).encode())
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


#: The learned attributes a :class:`Basis` becomes (``labels`` -> ``labels_``, ``A`` -> ``basis_``).
_BASIS_ATTRIBUTES = {"labels": "labels_", "rigid": "rigid_", "reference": "reference_", "neutral": "neutral_",
                     "rotation": "rotation_", "scales": "scales_", "offset": "offset_", "A": "basis_",
                     "solved": "solved_", "base": "base_", "space": "space_", "face": "face_", "method": "method_"}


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
        Geometric route: how capture markers find the rig (:func:`crossmap.markers.correspond.correspond`);
        ``auto`` matches labels or ``v<index>`` tracks and refuses a capture whose labels name
        nothing on the rig: closest points are a guess, made only when asked for.
    landmarks : mapping, optional
        Geometric route, ``correspondence="closest"``: capture label -> rig vertex index, anchoring
        the closest-point alignment.
    region : str or sequence of int, optional
        Geometric route, ``correspondence="closest"``: the rig region (a name of ``rig.regions`` or
        vertex indices) the capture covers.
    face : {"auto", "same", "other"}
        Geometric route: the capture shows the character's own face, or an actor's; ``auto``
        decides by how well the head-rigid markers fit the rig's
        (:data:`crossmap.mapper.geometric.SAME_FACE_TOLERANCE`).
    region_scale : bool
        Geometric route, ``face="other"``: the mouth's markers (within one mouth width of its
        centre) get a scale of their own in the actor → character transfer.
    head_markers : sequence of str, optional
        Labels of the head-rigid markers; default: the markers embedded on the rig's head-rigid
        region (by label, as the geometric route embeds them).
    smooth_head : bool
        Smooth the head poses over time before stabilizing (:func:`crossmap.maths.poses.smooth_poses`).
    alphas : sequence of float, optional
        Trained route: candidate ridge weights relative to the centred displacements' mean sum of
        squares per coordinate; default ``logspace(-7, 0, 15)``.
    cv : int >= 2
        Trained route: folds of whole takes (contiguous blocks of frames with one take).
    progress : bool
        Progress bars while solving long takes.
    prior : {"auto", "on", "off"} or ControlPrior
        Geometric route: a Gaussian prior over control combinations (:mod:`crossmap.solve.prior`)
        in the solve. ``auto``: the virtual actor's default prior for landmark-tracker captures
        (:mod:`crossmap.markers.trackers`), none for marker captures; ``on``: the default prior for
        any capture; a :class:`~crossmap.solve.prior.ControlPrior`: that one.
    prior_weight : float >= 0
        Multiplies the prior's weight, the data term's estimated noise variance.
    prior_relative : float > 0 or None
        The prior acts only along the directions of the controls whose data curvature is below
        this multiple of the prior's (:func:`crossmap.solve.prior.determined_rows`): what the
        markers see well keeps its motion. None: along every direction (the plain MAP estimate).
    antagonists : float >= 0
        Geometric route: weight (relative as ``prior_weight``) of ``(w_i + w_j)²`` over the
        antagonistic pairs of :data:`crossmap.solve.prior.ANTAGONISTS` (0: none).
    mouth_weight : float >= 0
        Geometric route, with a prior (or antagonists): the lip aperture and mouth width the markers
        measure (:func:`crossmap.mapper.geometric.mouth_sites`) join the data as rows of this weight
        (a coordinate's is 1), so the data settle them and the prior, acting only where the data see
        less than it, leaves that motion alone (0: none; learned at fit). 3: MediaPipe's tracks of
        renders, correlation with its own aperture/width 0.94/0.96, not 0.78/0.67 (RESULTS.md).
    """

    _parameter_constraints = {
        "rig": [Rig],
        "route": [StrOptions(set(ROUTES))],
        "l1": [Interval(Real, 0, None, closed="left")],
        "l2": [Interval(Real, 0, None, closed="left")],
        "smooth": [Interval(Real, 0, None, closed="left"), None],
        "neutral_frame": [Interval(Integral, 0, None, closed="left"), None],
        "correspondence": [StrOptions(set(METHODS))],
        "landmarks": [dict, None],
        "region": [str, "array-like", None],
        "face": [StrOptions(set(FACES))],
        "region_scale": ["boolean"],
        "head_markers": ["array-like", None],
        "smooth_head": ["boolean"],
        "alphas": ["array-like", None],
        "cv": [Interval(Integral, 2, None, closed="left")],
        "progress": ["boolean"],
        "prior": [StrOptions(set(PRIORS)), ControlPrior],
        "prior_weight": [Interval(Real, 0, None, closed="left")],
        "prior_relative": [Interval(Real, 0, None, closed="neither"), None],
        "antagonists": [Interval(Real, 0, None, closed="left")],
        "mouth_weight": [Interval(Real, 0, None, closed="left")],
    }

    def __init__(self, *, rig=None, route="geometric", l1=0.0, l2=0.0, smooth=None, neutral_frame=None,
                 correspondence="auto", landmarks=None, region=None, face="auto", region_scale=False,
                 head_markers=None, smooth_head=True, alphas=None, cv=5, progress=False, prior="auto",
                 prior_weight=1.0, prior_relative=1.0, antagonists=0.0, mouth_weight=3.0):
        self.rig = rig
        self.route = route
        self.l1 = l1
        self.l2 = l2
        self.smooth = smooth
        self.neutral_frame = neutral_frame
        self.correspondence = correspondence
        self.landmarks = landmarks
        self.region = region
        self.face = face
        self.region_scale = region_scale
        self.head_markers = head_markers
        self.smooth_head = smooth_head
        self.alphas = alphas
        self.cv = cv
        self.progress = progress
        self.prior = prior
        self.prior_weight = prior_weight
        self.prior_relative = prior_relative
        self.antagonists = antagonists
        self.mouth_weight = mouth_weight

    # -- parameters ---------------------------------------------------------------------------
    def _check_params(self) -> None:
        check_params(self)
        if (self.landmarks is not None or self.region is not None) and self.correspondence != "closest":
            raise CrossmapError("landmarks and region anchor closest-point matching; they need "
                                "correspondence='closest'")
        if self.alphas is not None:
            a = np.asarray(self.alphas, dtype=np.float64)
            if a.ndim != 1 or not len(a) or not (np.isfinite(a) & (a > 0)).all():
                raise CrossmapError("alphas must be a non-empty list of positive numbers")

    def _neutral_in(self, n_frames: int, what: str) -> int | None:
        if self.neutral_frame is not None and not self.neutral_frame < n_frames:
            raise CaptureError(f"neutral frame {self.neutral_frame} is past the end of {what} "
                               f"({n_frames} frames: 0 .. {n_frames - 1})")
        return None if self.neutral_frame is None else int(self.neutral_frame)

    def _rigid_columns(self, capture: Capture) -> np.ndarray:
        """Columns of ``capture``'s head-rigid markers (``head_markers`` or the rig's), for the
        routes that solve in the actor's space."""
        method = "vertices" if self.correspondence == "vertices" else "labels"
        rigid = head_rigid_labels(capture, self.rig, head_markers=self.head_markers, method=method)
        return np.array([capture.labels.index(label) for label in rigid], dtype=np.int64)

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
        self._check_params()
        rig = self.rig
        for attr in list(vars(self)):
            if attr.endswith("_") and not attr.startswith("_"):
                delattr(self, attr)
        trained = None
        if self.route == "geometric":
            if not isinstance(X, Capture):
                raise CrossmapError(f"the geometric route fits a Capture, got {type(X).__name__}")
            basis = fit_geometric(X, rig, neutral=self._neutral_in(X.n_frames, "the capture"),
                                  correspondence=self.correspondence, landmarks=self.landmarks,
                                  region=self.region, face=self.face,
                                  region_scale=self.region_scale, head_markers=self.head_markers,
                                  smooth_head=self.smooth_head)
        elif self.route == "key-face":
            if not isinstance(X, Capture) or not isinstance(y, KeyFaces):
                raise CrossmapError("the key-face route fits (keys capture, KeyFaces), got "
                                    f"({type(X).__name__}, {type(y).__name__})")
            basis = fit_key_faces(X, y, rig, self._rigid_columns(X))
        else:
            captures = [X] if isinstance(X, Capture) else list(X or [])
            rigid = self._rigid_columns(captures[0]) if captures and isinstance(captures[0], Capture) else None
            neutral = self._neutral_in(min((c.n_frames for c in captures if isinstance(c, Capture)), default=0),
                                       "a training capture")
            basis, trained = fit_trained(X, y, rig, rigid, neutral=neutral, alphas=self.alphas, cv=self.cv,
                                         smooth_head=self.smooth_head)
        self._learn(drop_unseen(basis, rig.controls), trained)
        if self.route == "geometric":
            self.tracker_ = tracker_of(X.labels) or ""
            self._fit_prior()
        return self

    def _learn(self, basis: Basis, trained: TrainedMap | None) -> None:
        """Keep the basis (and the trained route's map) as learned attributes (the mapper file's)."""
        for field, attr in _BASIS_ATTRIBUTES.items():
            setattr(self, attr, getattr(basis, field))
        rig = self.rig
        self.controls_ = tuple(rig.controls)
        self.lo_, self.hi_ = rig.ranges[:, 0].copy(), rig.ranges[:, 1].copy()
        self.rig_fingerprint_ = rig_fingerprint(rig)
        if trained is None:
            self.scale_ = float(np.median(np.einsum("ij,ij->j", self.basis_, self.basis_))) if self.solved_.size else 0.0
        else:
            inv = trained.inverse
            self.inv_mean_d_, self.inv_mean_w_, self.inv_sdd_, self.inv_sdw_ = inv.mean_d, inv.mean_w, inv.sdd, inv.sdw
            self.inv_alpha_, self.alpha_, self.cv_mse_ = inv.alpha, inv.alpha_rel, inv.cv_mse
            self.whiten_, self.scale_, self.forward_mse_ = trained.whiten, trained.scale, trained.forward_mse
        if not self.scale_ > 0:
            raise CrossmapError("the basis is zero: no solved control moves any marker")

    def _fit_prior(self) -> None:
        """The prior's rows over the solved controls (:func:`crossmap.solve.prior.prior_rows`) and the
        antagonistic pairs' (:func:`crossmap.solve.prior.antagonist_rows`), if any."""
        prior = self.prior
        if isinstance(prior, str):
            prior = default_prior() if prior == "on" or (prior == "auto" and self.tracker_) else None
        controls = [self.rig.controls[k] for k in self.solved_]
        if prior is not None:
            P, p = prior_rows(prior, controls)
            if len(P):
                self.prior_P_, self.prior_p_ = P, p
        R = antagonist_rows(controls)
        if self.antagonists > 0 and len(R):
            self.antagonist_R_ = R
        if self.mouth_weight > 0 and self._prior_terms() and (sites := mouth_sites(self.base_, self.rig)) is not None:
            self.mouth_sites_ = sites

    def _prior_terms(self) -> list:
        """The solve's extra terms ``(P, p, weight, relative)`` learned by :meth:`_fit_prior`."""
        terms = ([(self.prior_P_, self.prior_p_, self.prior_weight, self.prior_relative)]
                 if hasattr(self, "prior_P_") else [])
        if hasattr(self, "antagonist_R_"):
            terms.append((self.antagonist_R_, np.zeros(len(self.antagonist_R_)), self.antagonists, None))
        return terms

    def _trained(self) -> TrainedMap | None:
        """The trained route's map from the learned attributes (None for the other routes)."""
        if not hasattr(self, "whiten_"):
            return None
        inverse = InverseModel(self.inv_mean_d_, self.inv_mean_w_, self.inv_sdd_, self.inv_sdw_, self.inv_alpha_,
                               self.alpha_, np.empty(0), self.cv_mse_)
        return TrainedMap(inverse, self.whiten_, self.scale_, getattr(self, "forward_mse_", np.nan))

    # -- applying -----------------------------------------------------------------------------
    def _check_rig(self) -> None:
        check_is_fitted(self, "basis_")
        if not isinstance(self.rig, Rig):
            raise CrossmapError("the mapper has no rig; set one with set_params(rig=...) (load_mapper does)")
        if tuple(self.rig.controls) != self.controls_:
            raise CrossmapError(f"this mapper was fitted for a rig with controls {', '.join(self.controls_)}; "
                                f"the rig given has {', '.join(self.rig.controls)}")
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
        self._check_params()
        if not isinstance(capture, Capture):
            raise CrossmapError(f"transform needs a Capture, got {type(capture).__name__}")
        rig = self.rig
        if tracker_of(capture.labels):   # only the landmarks the mapper uses, without a warning about the rest
            used = set(self.labels_)
            capture = capture.select([label for label in capture.labels if label in used])
        # the geometric route's fit named the capture markers it left out already
        X = gather(capture, self.labels_, rig.units, what=_KNOWER[self.route], unknown=self.route != "geometric")
        check_capture_size(X, self.reference_, capture.units, rig.units)
        neutral = self._neutral_in(capture.n_frames, "the capture")
        stab = stabilize_take(X, self.rigid_, reference=self.reference_, smooth_head=self.smooth_head)
        D = stab.X - (self.neutral_ if neutral is None else stab.X[neutral])
        Y = self.scales_[:, None] * (D @ self.rotation_.T) - self.offset_
        trained = self._trained()
        A, targets = (self.basis_, Y.reshape(len(Y), -1)) if trained is None else trained_system(trained, D)
        sol, smooth = self._solve(A, targets)
        w = np.tile(self.lo_, (len(Y), 1))
        w[:, self.solved_] = sol.w
        fitted = (sol.w @ self.basis_.T).reshape(Y.shape)
        unsolved = tuple(self.controls_[k] for k in np.setdiff1d(np.arange(len(self.controls_)), self.solved_))
        return Retarget(Curves(w, self.controls_, capture.fps, capture.start), Y, fitted, self.base_, self.labels_,
                        self.space_, rig.units, sol, smooth, stab, unsolved, self.method_)

    def _solve(self, A, Y) -> tuple[S.Solution, float]:
        lo, hi = self.lo_[self.solved_], self.hi_[self.solved_]
        data = S.precompute(A, lo, hi, l2=self.l2 * self.scale_, l1=self.l1 * self.scale_)
        terms = self._prior_terms()
        if terms:
            mouth = (mouth_rows(self.mouth_sites_, len(A) // 3), self.mouth_weight) if hasattr(self, "mouth_sites_") \
                else None
            A, Y = with_prior(data, A, Y, terms, mouth)
            data = S.precompute(A, lo, hi, l2=self.l2 * self.scale_, l1=self.l1 * self.scale_)
        if self.smooth == 0 or len(Y) < 3:
            return S.solve_frames(data, Y, progress=self.progress), 0.0
        if self.smooth is None:
            mu1, mu2 = S.choose_smoothing(data, Y)
        else:
            mu1, mu2 = 0.0, float(self.smooth) * self.scale_
        return S.solve_take(data, Y, mu1=mu1, mu2=mu2, progress=self.progress), mu2 / self.scale_
