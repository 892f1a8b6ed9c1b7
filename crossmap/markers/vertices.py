"""Dense tracks: a capture whose label ``v<index>`` is rig vertex ``index`` (a registered mesh
sequence on the rig's own topology).

Each vertex is embedded on the first face that uses it with a one-hot barycentric weight, so every
route yields the same face + barycentric form (and the solver samples vertices and sites alike).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from crossmap.errors import CaptureError
from crossmap.markers.embedding import Embedding
from crossmap.markers.labels import _ignored, _unique_labels
from crossmap.validation import shown

__all__ = ["VERTEX_LABEL", "match_vertices"]


VERTEX_LABEL = re.compile(r"v(\d+)")


def match_vertices(labels: Sequence[str], rig, *, strict: bool = False) -> Embedding:
    """Route (b): dense tracks, label ``v<index>`` = rig vertex ``index``.

    Each vertex is embedded on the first face that uses it with a one-hot barycentric weight,
    so :func:`embedding_basis` samples exactly that vertex's deltas.

    Parameters
    ----------
    labels : sequence of str, length n_markers
    rig : Rig
    strict : bool
        Raise instead of warning when some labels are not ``v<index>``.

    Returns
    -------
    Embedding (``method="vertices"``, no similarity)

    Raises
    ------
    CaptureError
        Duplicate labels or vertices (``v7`` and ``v007``), an index outside the rig, a vertex
        no face uses, no ``v<index>`` label at all, or other labels when ``strict``.
    """
    labels = _unique_labels(labels)
    parsed = [(m, VERTEX_LABEL.fullmatch(label)) for m, label in enumerate(labels)]
    markers = np.asarray([m for m, hit in parsed if hit], dtype=np.int64)
    if not len(markers):
        raise CaptureError(f"no capture label is a vertex label 'v<index>': capture labels {shown(labels)}")
    verts = np.asarray([int(hit.group(1)) for _, hit in parsed if hit], dtype=np.int64)
    out = verts >= rig.n_verts
    if out.any():
        bad = labels[markers[np.argmax(out)]]
        raise CaptureError(f"label {bad!r} names vertex {verts[np.argmax(out)]} but the rig has "
                           f"{rig.n_verts} vertices (v0 .. v{rig.n_verts - 1})")
    if len(np.unique(verts)) != len(verts):
        v = next(v for v in verts if (verts == v).sum() > 1)
        raise CaptureError(f"capture labels {' and '.join(repr(labels[m]) for m in markers[verts == v])} "
                           f"both name vertex {v}")
    _ignored([label for label, (_, hit) in zip(labels, parsed) if not hit],
             "whose labels are not 'v<index>'", strict)
    corners = rig.F.shape[1]
    flat = rig.F.reshape(-1)
    order = np.argsort(flat, kind="stable")
    first = np.full(rig.n_verts, -1, dtype=np.int64)
    head = np.unique(flat[order], return_index=True)
    first[head[0]] = order[head[1]]
    pos = first[verts]
    if (pos < 0).any():
        k = int(np.argmax(pos < 0))
        raise CaptureError(f"label {labels[markers[k]]!r}: vertex {verts[k]} is on no face of the rig, so it "
                           f"cannot be embedded")
    bary = np.zeros((len(verts), corners))
    bary[np.arange(len(verts)), pos % corners] = 1.0
    return Embedding(markers, tuple(labels[m] for m in markers), pos // corners, bary, "vertices")
