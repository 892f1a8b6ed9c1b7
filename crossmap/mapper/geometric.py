"""The geometric route: the rig's own deltas at the captured markers' sites are the basis.

The capture's markers are embedded on the rig (:func:`crossmap.markers.correspond.correspond`:
labels -> marker sites, ``v<index>`` -> vertices, or closest points) and ``A`` is the rig's deltas
there. When the capture shows the character's own face (``face="same"``: actor = character, or a
mesh sequence registered on the rig) the head frame is the rig's: the head-rigid markers are
fitted to the rig's head-rigid sites and displacements are taken from the rig's own neutral, so
no capture frame has to be perfectly neutral. For an actor's face (``face="other"``)
displacements are taken from the capture's neutral frame and mapped into the character's space
by the similarity (Umeyama, with scale) between the actor's stabilized neutral and the
character's sites, optionally with a scale of their own for the mouth (``region_scale``).
A video tracker's landmarks (:mod:`crossmap.markers.trackers`) meet the rig through its sites
named by the landmarks, are held by the tracker's head-rigid landmarks and measured from a rest
frame, always as an actor's face.
"""

from __future__ import annotations

import warnings

import numpy as np

from crossmap.errors import CaptureError, CorrespondenceWarning, RigError
from crossmap.headframe.take import stabilize_take
from crossmap.mapper.basis import Basis
from crossmap.markers.correspond import correspond
from crossmap.markers.trackers import landmark_rig, rest_frames, tracker_of
from crossmap.markers.transfer import region_scales
from crossmap.maths.rigid import similarity_transform
from crossmap.solve.prior import emphasis_rows

__all__ = ["SAME_FACE_TOLERANCE", "fit_geometric", "mouth_sites", "mouth_rows"]

#: ``face="auto"`` takes the capture for the character's own face when, after the best similarity
#: of its head-rigid markers onto the rig's head-rigid sites (which no expression moves), their RMS
#: distance is below this fraction of the rig's diagonal: marker noise (0.2-0.5 mm) stays well
#: below it, while two different heads differ by 0.5-7 mm there (the authored characters).
SAME_FACE_TOLERANCE = 0.0025


def _same_face(P, Q, rig) -> bool:
    """The head-rigid markers ``P`` (one frame, rig units) fit the rig's head-rigid sites ``Q``."""
    ok = np.isfinite(P).all(axis=1)
    if ok.sum() < 3:
        return False
    sim = similarity_transform(P[ok], Q[ok])
    rms = float(np.sqrt((np.linalg.norm(sim.apply(P[ok]) - Q[ok], axis=1) ** 2).mean()))
    return rms <= SAME_FACE_TOLERANCE * rig.diagonal


def _mouth_markers(rig, sites) -> np.ndarray:
    """Positions of the sites within one mouth width of the mouth's centre."""
    corners = rig.V[rig.region("mouth_corners")[:2]]
    centre = corners.mean(axis=0)
    return np.flatnonzero(np.linalg.norm(sites - centre, axis=1) <= rig.mouth_width())


def mouth_sites(sites, rig) -> np.ndarray | None:
    """The sites the lip aperture and mouth width are read between: the sites nearest the mouth's
    middle above and below the line the lips meet on (within a fifth of the mouth width of the
    middle and 0.4 of it of the line: an outer-lip site where the lip's own is missing, never the
    nose or chin), and those nearest the two mouth corners (within 0.11 of it: the characters' and
    ICT's corner sites lie 0.02-0.08 from their corners, the nearest other sites 0.14-0.21).

    Parameters
    ----------
    sites : (n_markers, 3) float64
        The markers' places on the rig (rig units, y up).
    rig : crossmap.Rig with ``lips_upper`` and ``mouth_corners`` regions

    Returns
    -------
    (4,) int64 positions in ``sites``: upper lip, lower lip, two corners; None where the markers
    have no such sites (or the rig no such regions).
    """
    try:
        corners, upper = rig.V[rig.region("mouth_corners")[:2]], rig.V[rig.region("lips_upper")]
    except RigError:
        return None
    width = rig.mouth_width()
    middle = corners.mean(axis=0)[0]
    line = upper[np.argmin(np.abs(upper[:, 0] - middle)), 1]
    dx, dy = sites[:, 0] - middle, sites[:, 1] - line
    near = (np.abs(dx) < 0.2 * width) & (np.abs(dy) < 0.4 * width)
    lips = [np.where(near & side, np.hypot(dx, dy), np.inf) for side in (dy >= 0, dy < 0)]
    ends = [np.linalg.norm(sites - c, axis=1) for c in corners]
    found = [int(np.argmin(d)) for d in lips + ends]
    if not np.isfinite([lips[0][found[0]], lips[1][found[1]]]).all() or found[2] == found[3] \
            or max(ends[0][found[2]], ends[1][found[3]]) > 0.11 * width:
        return None
    return np.array(found, dtype=np.int64)


def mouth_rows(found, n_markers: int) -> np.ndarray:
    """The rows (:func:`crossmap.solve.prior.emphasis_rows`) reading the lip aperture (the upper
    lip's height over the lower's) and the mouth width (one corner's x over the other's) between
    the sites :func:`mouth_sites` found, of ``n_markers``."""
    up, low, right, left = (int(i) for i in found)
    return emphasis_rows([(up, low, 1), (right, left, 0)], n_markers)


def fit_geometric(capture, rig, *, neutral: int | None = None, correspondence: str = "auto", landmarks=None,
                  region=None, face: str = "auto", region_scale: bool = False, head_markers=None,
                  smooth_head: bool = True) -> Basis:
    """The geometric route's basis for ``capture`` on ``rig`` (parameters as :class:`CrossMapper`'s;
    ``neutral`` the checked neutral frame or None)."""
    frame = int(np.argmax(capture.visible.sum(axis=1))) if neutral is None else neutral
    rest = [frame]   # the frames whose mean (stabilized) shape displacements are taken from
    if tracker_of(capture.labels) is not None:
        # video landmarks: the rig with sites named by them, the tracker's head-rigid landmarks,
        # displacements from the rest frames (every frame shows every landmark), never "same face"
        if neutral is None:
            rest = rest_frames(capture)
            frame = int(rest[0])
        setup = landmark_rig(rig, capture, neutral=frame)
        rig, capture = setup.rig, capture.select(setup.labels)
        head_markers = setup.head if head_markers is None else head_markers
        face = "other" if face == "auto" else face
    emb = correspond(capture, rig, method=correspondence, neutral=frame, head_markers=head_markers,
                     landmarks=landmarks, region=region)
    labels, rigid = list(emb.labels), emb.rigid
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
        stab = stabilize_take(X, rigid, frame=frame, smooth_head=smooth_head)
        reference = stab.reference
        with warnings.catch_warnings():   # a marker unseen in every rest frame stays NaN: left out below
            warnings.simplefilter("ignore", RuntimeWarning)
            neutral_ = np.nanmean(stab.X[rest], axis=0)
        keep = np.flatnonzero(np.isfinite(neutral_[:, 0]))
        if len(keep) < len(labels):
            warnings.warn(f"markers missing from the neutral frame {frame} are left out: "
                          f"{', '.join(labels[i] for i in np.setdiff1d(np.arange(len(labels)), keep))}",
                          CorrespondenceWarning, stacklevel=3)
        sim = similarity_transform(neutral_[keep], sites[keep])
        rotation = sim.R
        scales = np.full(len(labels), sim.s)
        if region_scale:
            scales = region_scales(neutral_, sites, sim, {"mouth": _mouth_markers(rig, sites)})
    A = emb.basis(rig).reshape(len(labels), 3, -1)[keep].reshape(3 * len(keep), -1)
    return Basis(tuple(labels[i] for i in keep), np.flatnonzero(np.isin(keep, rigid)), reference[keep],
                 neutral_[keep], rotation, scales[keep], np.zeros((len(keep), 3)), A,
                 np.arange(rig.n_controls), sites[keep], "character", face, emb.method)
