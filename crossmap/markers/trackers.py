"""Video face trackers (MediaPipe Face Mesh, OpenFace): where their landmarks sit on a rig.

A tracker's capture is recognized by its labels (``mp<index>``: MediaPipe, ``of<index>``:
OpenFace, as :mod:`crossmap.io.mediapipe` and :mod:`crossmap.io.openface` write them). The
shipped tables (``crossmap/data/trackers.json``, derived and checked by
``tools/tracker_tables.py``: MediaPipe run on pyvista renders of the characters) give

- ``sites``: landmark -> one of the 40 marker sites the characters carry (``Corner_L``, ...);
- ``ibug68``: landmark -> ``lm00`` ... ``lm67``, the iBUG-68 sites of an ICT-FaceKit rig;
- ``rigid``: the landmarks rigid enough to hold the head frame (nose bridge, inner eye corners,
  forehead; never the jaw line, which the tracker slides along the face's outline).

:func:`landmark_rig` gives a retarget what the geometric route needs: the rig with marker sites
named by the landmarks. Landmarks of the table whose site the rig has sit on that site; rigid
landmarks without a site are put at their closest point on the rig after the similarity that
maps the capture's neutral onto the sites; a rig with none of the table's sites gets every
table landmark by the closest-point route (:func:`crossmap.markers.closest.closest_point`).
"""

from __future__ import annotations

import functools
import json
import re
import warnings
from dataclasses import dataclass
from importlib import resources

import numpy as np

from crossmap.core.capture import Capture
from crossmap.core.rig import Rig, Sites
from crossmap.errors import CaptureError, CorrespondenceWarning
from crossmap.markers.closest import _RigSurface, closest_point
from crossmap.maths.rigid import similarity_transform
from crossmap.validation import convert_units

__all__ = ["TRACKERS", "MOUTH", "tracker_of", "tables", "LandmarkSetup", "landmark_rig", "used_landmarks",
           "rest_frame", "rest_frames", "mouth_measures"]

#: tracker -> (label prefix, landmark counts, description)
TRACKERS = {"mediapipe": ("mp", (468, 478), "MediaPipe Face Mesh"), "openface": ("of", (68,), "OpenFace 2.x (iBUG-68)")}
_LABEL = {name: re.compile(rf"{prefix}(\d+)") for name, (prefix, _, _) in TRACKERS.items()}
#: fewest landmarks on sites for the site route, and fewest rigid landmarks to hold the head
_MIN_SITES, _MIN_RIGID = 6, 3
#: per tracker: the lips' outer centres (upper, lower), the mouth corners and a nose-bridge landmark
#: (the outer contour: trackers place the inner one worst, where the lips meet)
MOUTH = {"mediapipe": ("mp0", "mp17", "mp61", "mp291", "mp168"), "openface": ("of51", "of57", "of48", "of54", "of27")}
#: the rest frame: lips this closed (a quantile of the aperture), and the stillest over this long,
#: of the mouth's shape smoothed over this long
_CLOSED, _STILL_S, _SMOOTH_S = 0.3, 0.4, 0.2


def tracker_of(labels) -> str | None:
    """``"mediapipe"`` or ``"openface"`` when every label is that tracker's, else None."""
    labels = list(labels)
    for name, pattern in _LABEL.items():
        if labels and all(pattern.fullmatch(label) for label in labels):
            return name
    return None


@functools.cache
def tables() -> dict:
    """The shipped landmark tables: ``{tracker: {"sites": {label: site}, "ibug68": {...}, "rigid": [...]}}``."""
    text = resources.files("crossmap").joinpath("data/trackers.json").read_text(encoding="utf-8")
    return json.loads(text)


def used_landmarks(capture: Capture) -> list[str]:
    """The labels of a tracker capture that any table uses (sites, iBUG-68 or rigid), in capture order."""
    table = tables()[tracker_of(capture.labels)]
    used = set(table["sites"]) | set(table["ibug68"]) | set(table["rigid"])
    return [label for label in capture.labels if label in used]


@dataclass(frozen=True, eq=False)
class LandmarkSetup:
    """How a tracker capture meets a rig.

    Attributes
    ----------
    rig : Rig
        The rig with marker sites labelled by landmarks (the same V, F, B, controls).
    labels : tuple of str
        The landmarks that have a site, in capture order.
    head : tuple of str
        The head-rigid landmarks among them.
    route : {"sites", "ibug68", "closest"}
        Which table placed them.
    """

    rig: Rig
    labels: tuple
    head: tuple
    route: str


def _neutral(capture: Capture, labels, frame: int, units: str) -> np.ndarray:
    return convert_units(capture.select(labels).points[frame], capture.units, units)


def landmark_rig(rig: Rig, capture: Capture, *, neutral: int) -> LandmarkSetup:
    """Marker sites for a tracker capture's landmarks on ``rig`` (see the module docstring).

    Parameters
    ----------
    rig : Rig
    capture : Capture
        Labels ``mp<index>`` or ``of<index>``.
    neutral : int
        The capture frame whose landmarks place the sites that the tables do not give.

    Raises
    ------
    CaptureError
        Not a tracker capture, or fewer than three head-rigid landmarks seen in the neutral.
    """
    tracker = tracker_of(capture.labels)
    if tracker is None:
        raise CaptureError("not a landmark-tracker capture (labels mp<index> or of<index>)")
    table = tables()[tracker]
    present = set(capture.labels)
    seen = set(np.asarray(capture.labels)[np.isfinite(capture.points[neutral, :, 0])])
    site_of = {label: i for i, label in enumerate(rig.sites.labels)}
    routes = {key: {m: s for m, s in table[key].items() if s in site_of and m in present} for key in ("sites", "ibug68")}
    route = max(routes, key=lambda k: len(routes[k]))
    aliases = routes[route]
    rigid = [m for m in table["rigid"] if m in seen]
    if len(rigid) < _MIN_RIGID:
        raise CaptureError(f"the neutral frame {neutral} shows {len(rigid)} of the tracker's head-rigid landmarks "
                           f"({', '.join(table['rigid'])}); stabilization needs {_MIN_RIGID}")
    if len(aliases) >= _MIN_SITES:
        placed = [m for m in capture.labels if m in aliases]
        faces = rig.sites.faces[[site_of[aliases[m]] for m in placed]]
        bary = rig.sites.bary[[site_of[aliases[m]] for m in placed]]
        extra = [m for m in rigid if m not in aliases]
        if extra:
            on = [m for m in placed if m in seen]
            sim = similarity_transform(_neutral(capture, on, neutral, rig.units),
                                       rig.site_neutral()[[site_of[aliases[m]] for m in on]])
            f_extra, b_extra, _ = _RigSurface(rig).embed(sim.apply(_neutral(capture, extra, neutral, rig.units)))
            placed, faces, bary = placed + extra, np.concatenate([faces, f_extra]), np.vstack([bary, b_extra])
    else:
        route = "closest"
        placed = [m for m in used_landmarks(capture) if m in seen]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CorrespondenceWarning)
            emb = closest_point(_neutral(capture, placed, neutral, rig.units), rig)
        faces, bary = emb.faces, emb.bary
    order = np.argsort([capture.labels.index(m) for m in placed])
    labels = tuple(placed[i] for i in order)
    sites = Sites(labels, np.asarray(faces)[order], np.asarray(bary)[order])
    out = Rig(rig.V, rig.F, rig.B, rig.controls, ranges=rig.ranges, regions=rig.regions, sites=sites, units=rig.units)
    return LandmarkSetup(out, labels, tuple(m for m in labels if m in rigid), route)


def mouth_measures(capture: Capture) -> tuple[np.ndarray, np.ndarray]:
    """(n_frames,) lip opening and mouth width of a tracker capture, in its units (NaN where lost):
    the distance between the lips' outer centres and between the mouth corners."""
    upper, lower, left, right, _ = (capture.index(m) for m in MOUTH[tracker_of(capture.labels)])
    X = capture.points
    return np.linalg.norm(X[:, upper] - X[:, lower], axis=1), np.linalg.norm(X[:, left] - X[:, right], axis=1)


def rest_frames(capture: Capture) -> np.ndarray:
    """The frames of a tracker capture that best show the face at rest, to measure from.

    Every frame of a tracker capture shows every landmark, so "the fullest frame" says nothing,
    and the first frame may be mid-word. At rest the lips are closed and the mouth holds still
    (silence before, between and after phrases), while a bilabial closes the lips only for a
    moment: of the frames whose lip aperture is in the lowest ``_CLOSED`` fraction, the one
    whose mouth moves least over ``_STILL_S`` seconds around it. The mouth's shape is measured
    by the distances of the lip landmarks to the nose bridge, which head motion does not change,
    smoothed over ``_SMOOTH_S`` first: a tracker's jitter (MediaPipe's on rendered faces moves
    the lips 1-3 mm from frame to frame) would otherwise rule the speed, and the stillest frame
    would be where the jitter happens to be small rather than where the face rests.

    Returns
    -------
    frames : (m,) int
        The rest frame first, then the other frames of its still window where the face was found:
        their mean is the rest shape with the tracker's jitter averaged down.
    """
    from scipy.ndimage import uniform_filter1d

    aperture, _ = mouth_measures(capture)
    *lips, bridge = (capture.index(m) for m in MOUTH[tracker_of(capture.labels)])
    X = capture.points
    shape = np.linalg.norm(X[:, lips] - X[:, [bridge]], axis=2)            # (n_frames, 4)
    ok = np.isfinite(aperture) & np.isfinite(shape).all(axis=1)
    if not ok.any():
        raise CaptureError("the tracker lost the face in every frame")
    # lost frames take their neighbours' shape for the smoothing, and count as moving below
    filled = np.column_stack([np.interp(np.arange(len(X)), np.flatnonzero(ok), s[ok]) for s in (aperture, *shape.T)])
    filled = uniform_filter1d(filled, max(1, int(round(_SMOOTH_S * capture.fps))), axis=0, mode="nearest")
    aperture = np.where(ok, filled[:, 0], np.nan)
    step = np.linalg.norm(np.diff(filled[:, 1:], axis=0), axis=1)
    speed = np.r_[step[:1], step] if len(step) else np.zeros(1)
    speed[~ok] = np.inf
    window = max(1, int(round(_STILL_S * capture.fps)))
    moving = uniform_filter1d(np.minimum(speed, 1e6), window, mode="nearest")
    closed = ok & (aperture <= np.quantile(aperture[ok], _CLOSED))
    rest = int(np.flatnonzero(closed)[np.argmin(moving[closed])])
    start = min(max(0, rest - window // 2), max(0, len(X) - window))   # the window kept inside the take
    around = np.arange(start, min(len(X), start + window))
    return np.r_[rest, [f for f in around if f != rest and ok[f]]].astype(int)


def rest_frame(capture: Capture) -> int:
    """The frame of a tracker capture that best shows the face at rest (the first of :func:`rest_frames`)."""
    return int(rest_frames(capture)[0])
