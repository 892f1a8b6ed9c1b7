"""Putting a capture's markers in correspondence with a rig, once, for every route.

:func:`correspond` runs one of three matchers on a :class:`crossmap.Capture`:

(a) **labels** (:mod:`crossmap.markers.labels`): a capture label names one of the rig's marker
    sites (``rig.sites``), optionally behind a ``Subject:`` namespace as Vicon writes them;
(b) **dense tracks** (:mod:`crossmap.markers.vertices`): label ``v<index>`` is rig vertex ``index``;
(c) **another topology** (:mod:`crossmap.markers.closest`): each point's closest point on the
    rig's neutral surface after a similarity alignment,

and adds what the routes need: which embedded markers are head-rigid (on the rig's head-rigid
region, or the labels given), the similarity that maps the capture (its own units) into the rig's
space (Umeyama with scale: for an actor ≠ character it maps actor displacements into character
space, :func:`crossmap.markers.transfer.transfer_displacements`), each point's distance from its
site after that map, and the unit check (:mod:`crossmap.markers.size`): a capture whose neutral
is far off the rig's size (10x, 1000x) is a :class:`crossmap.errors.CaptureError` naming both
sizes, whatever its header says.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from crossmap.core.rig import on_head_rigid
from crossmap.errors import CaptureError, CorrespondenceWarning
from crossmap.markers.closest import closest_point
from crossmap.markers.embedding import Embedding
from crossmap.markers.labels import NO_MATCH_HINT, LabelLookup, _ignored, match_labels
from crossmap.markers.size import check_size
from crossmap.markers.vertices import VERTEX_LABEL, match_vertices
from crossmap.maths.rigid import Similarity, similarity_transform
from crossmap.validation import convert_units, shown

__all__ = ["METHODS", "correspond", "head_rigid_markers", "head_rigid_labels"]

#: How :func:`correspond` may match markers (``auto`` picks one from the labels).
METHODS = ("auto", "labels", "vertices", "closest")


def _neutral_of(capture, neutral) -> np.ndarray:
    X = capture.points
    if neutral is None:
        return X[int(np.argmax(capture.visible.sum(axis=1)))]
    if np.ndim(neutral) == 0:
        if not isinstance(neutral, (int, np.integer)) or not 0 <= neutral < capture.n_frames:
            raise CaptureError(f"neutral frame must be an integer in [0, {capture.n_frames}), got {neutral!r}")
        return X[int(neutral)]
    N = np.asarray(neutral, dtype=np.float64)
    if N.shape != (capture.n_markers, 3):
        raise CaptureError(f"neutral positions must be ({capture.n_markers}, 3), got {N.shape}")
    return N


def _anchors_from(labels, seen, landmarks, rig):
    """Anchors for the closest-point route, as positions within ``seen`` and rig points.

    From ``landmarks`` (capture label or marker index -> rig vertex) and from labels that
    name rig sites.
    """
    where = {int(m): k for k, m in enumerate(seen)}
    site_of = LabelLookup(rig.sites.labels)
    idx, pts = [], []
    for m, k in where.items():
        site = site_of(labels[m])
        if site is not None:
            idx.append(k)
            pts.append(rig.site_neutral()[site])
    for key, vertex in (landmarks or {}).items():
        m = labels.index(key) if isinstance(key, str) and key in labels else key
        if not isinstance(m, (int, np.integer)) or not 0 <= m < len(labels):
            raise CaptureError(f"landmark {key!r} is neither a capture label nor a marker index")
        if not isinstance(vertex, (int, np.integer)) or not 0 <= vertex < rig.n_verts:
            raise CaptureError(f"landmark {key!r} names vertex {vertex!r}; the rig has vertices 0 .. {rig.n_verts - 1}")
        if int(m) not in where:
            raise CaptureError(f"landmark {key!r} (marker {labels[m]!r}) is missing from the neutral")
        idx.append(where[int(m)])
        pts.append(rig.V[int(vertex)])
    return (np.asarray(idx, dtype=np.int64), np.asarray(pts).reshape(-1, 3)) if idx else None


def correspond(capture, rig, *, method: str = "auto", neutral=None, strict: bool = False,
               landmarks: Mapping | None = None, region=None, head_markers: Sequence[str] | None = None) -> Embedding:
    """Put a capture's markers in correspondence with a rig: the embedding, its head-rigid markers,
    the similarity into the rig's space and the unit check.

    Parameters
    ----------
    capture : Capture
    rig : Rig
    method : {"auto", "labels", "vertices", "closest"}
        ``auto``: ``vertices`` when every label is ``v<index>``, ``labels`` when some label
        names a rig site (:class:`~crossmap.markers.labels.LabelLookup`), else an error:
        closest-point matching guesses, so it runs only when asked for.
    neutral : int, (n_markers, 3) float or None
        The neutral frame, or neutral positions (e.g. the stabilized neutral frame, so that
        the similarity relates stabilized capture space to rig space). Default: the first
        frame with the most visible markers.
    strict : bool
        Unknown labels raise instead of warning (``labels``, ``vertices``).
    landmarks : mapping, optional
        ``closest`` only: capture label (or marker index) -> rig vertex index, anchoring the
        alignment; labels that name rig sites anchor it too.
    region : str or (k,) int, optional
        ``closest`` only: the rig region the capture covers.
    head_markers : sequence of str, optional
        Labels of the markers that move with the skull; default: the embedded markers on the
        rig's head-rigid region (:func:`crossmap.core.rig.on_head_rigid`).

    Returns
    -------
    Embedding
        With ``rigid`` (which of its markers are head-rigid), ``similarity`` (capture
        coordinates in capture units -> rig space, Umeyama with scale on the neutral's visible
        matched markers), ``residual`` (rig units) and ``unit_factor``.

    Raises
    ------
    CaptureError
        ``auto`` with no label naming a rig site (the message shows a few labels of each side),
        label problems (see the matchers), head markers that are not embedded, a bad neutral,
        too few visible markers in the neutral for a similarity, or a size mismatch beyond
        ``UNIT_TOLERANCE`` (unit check).

    Warns
    -----
    CorrespondenceWarning
        Ignored markers (unknown labels; ``closest``: markers missing from the neutral).
    """
    if method not in METHODS:
        raise CaptureError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    labels = capture.labels
    if method == "auto":
        if all(VERTEX_LABEL.fullmatch(label) for label in labels):
            method = "vertices"
        elif LabelLookup(rig.sites.labels).matches_any(labels):
            method = "labels"
        else:
            sites = f"rig sites {shown(rig.sites.labels)}" if len(rig.sites) else "the rig has no marker sites"
            raise CaptureError(f"no capture label names a marker site of the rig, nor is every label a vertex "
                               f"'v<index>': capture labels {shown(labels)}; {sites}; {NO_MATCH_HINT}")
    u = convert_units(1.0, capture.units, rig.units)
    N = _neutral_of(capture, neutral) * u
    if method == "closest":
        seen = np.flatnonzero(np.isfinite(N).all(axis=1))
        _ignored([labels[m] for m in np.flatnonzero(~np.isfinite(N).all(axis=1))],
                 "missing from the neutral (closest-point route)", strict=False)
        if len(seen) < 3:
            raise CaptureError(f"the neutral shows {len(seen)} markers; the closest-point route needs 3")
        anchors = _anchors_from(labels, seen, landmarks, rig)
        emb = closest_point(N[seen], rig, anchors=anchors, region=region)
        emb = replace(emb, markers=seen, labels=tuple(labels[m] for m in seen))
        check_size(N[seen], emb.neutral(rig), capture.units, rig.units)
        sim = emb.similarity
        return replace(emb, similarity=Similarity(sim.s * u, sim.R, sim.t), unit_factor=u,
                       rigid=_rigid(emb, rig, head_markers, labels))
    emb = match_labels(labels, rig, strict=strict) if method == "labels" else match_vertices(labels, rig, strict=strict)
    P, Q = N[emb.markers], emb.neutral(rig)
    check_size(P, Q, capture.units, rig.units)
    visible = np.isfinite(P).all(axis=1)
    if visible.sum() < 3:
        raise CaptureError(f"the neutral shows {int(visible.sum())} of the {len(emb)} matched markers; "
                           f"a similarity to the rig needs 3")
    sim = similarity_transform(P, Q)
    residual = np.linalg.norm(sim.apply(P) - Q, axis=1)
    return replace(emb, similarity=Similarity(sim.s * u, sim.R, sim.t), residual=residual, unit_factor=u,
                   rigid=_rigid(emb, rig, head_markers, labels))


def _rigid(emb: Embedding, rig, head_markers, labels) -> np.ndarray:
    """Positions within ``emb`` of its head-rigid markers: ``head_markers`` (labels among the
    capture's ``labels``) or those on the rig's head-rigid region."""
    if head_markers is None:
        return np.flatnonzero(on_head_rigid(rig, emb.faces, emb.bary)).astype(np.int64)
    lost = [str(h) for h in head_markers if str(h) not in labels]
    if lost:
        raise CaptureError(f"head markers not among the capture's markers: {', '.join(lost)}")
    where = {label: i for i, label in enumerate(emb.labels)}
    apart = [str(h) for h in head_markers if str(h) not in where]
    if apart:
        raise CaptureError(f"head markers that correspond to no point of the rig: {', '.join(apart)}")
    return np.array([where[str(h)] for h in head_markers], dtype=np.int64)


def head_rigid_markers(embedding, rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 capture marker indices whose embedding on ``rig`` is head-rigid.

    Parameters
    ----------
    embedding
        A correspondence (:class:`crossmap.markers.embedding.Embedding`, or anything with ``markers``
        (n,) capture indices, ``faces`` (n,) and ``bary`` (n, corners) on ``rig.F``). Dense
        vertex tracks embed a vertex with a one-hot weight, so this picks the tracked vertices
        of the head-rigid region.
    rig : Rig

    Returns
    -------
    (m,) int64, sorted as in the embedding.
    """
    mask = on_head_rigid(rig, embedding.faces, embedding.bary, rtol)
    return np.asarray(embedding.markers, dtype=np.int64)[mask]


def head_rigid_labels(capture, rig=None, *, head_markers: Sequence[str] | None = None,
                      method: str = "labels") -> tuple[str, ...]:
    """Labels of the capture's head-rigid markers, for the routes that solve in the actor's space.

    ``head_markers`` when given (they must be the capture's), else the markers that
    :func:`correspond` (by ``method``, ``"labels"`` or ``"vertices"``) embeds on the rig's
    head-rigid region. Raises :class:`CaptureError` with fewer than three.
    """
    if head_markers is not None:
        names = tuple(str(h) for h in head_markers)
        lost = [h for h in names if h not in capture.labels]
        if lost:
            raise CaptureError(f"head markers not among the capture's markers: {', '.join(lost)}")
    elif rig is None:
        raise CaptureError("stabilization needs the head-rigid markers: give a rig or their labels")
    else:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", CorrespondenceWarning)
                emb = correspond(capture, rig, method=method)
        except CaptureError as e:
            raise CaptureError(f"cannot tell the head-rigid markers from the rig ({e}); give their labels") \
                from None
        names = emb.rigid_labels
    if len(names) < 3:
        raise CaptureError(f"{len(names)} head-rigid markers found; stabilization needs 3 (give the labels "
                           "of markers that move with the skull)")
    return names
