"""Which capture marker is which: labels matched to the names a rig (or a fitted mapper) knows.

One label rule for every route: a capture label names a marker exactly or by its part after the
last ``:`` (:func:`bare_label`: Vicon writes ``Subject:ULip_C``). :func:`match_labels` embeds
labelled markers on the rig's marker sites; :func:`match_columns` and :func:`gather` find a
fitted mapper's markers in a new capture. Labels that match nothing are ignored with one
:class:`~crossmap.errors.CorrespondenceWarning` (or an error when ``strict``); when nothing
matches at all, the error shows a few labels of each side.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from crossmap.errors import CaptureError, CorrespondenceWarning
from crossmap.markers.embedding import Embedding
from crossmap.validation import convert_units, shown

__all__ = ["bare_label", "match_labels", "match_columns", "gather"]


def bare_label(label: str) -> str:
    """A capture label without its ``Subject:`` namespace (the part after the last ``:``)."""
    return label.rsplit(":", 1)[-1]


def _unique_labels(labels) -> tuple[str, ...]:
    labels = tuple(str(x) for x in labels)
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise CaptureError(f"duplicate capture labels: {', '.join(dup)}")
    return labels


def _ignored(unknown, what: str, strict: bool) -> None:
    if not unknown:
        return
    message = f"capture markers {what} are ignored: {shown(unknown)}"
    if strict:
        raise CaptureError(message.replace("are ignored", "(strict)"))
    warnings.warn(message, CorrespondenceWarning, stacklevel=3)


def match_labels(labels: Sequence[str], rig, *, strict: bool = False) -> Embedding:
    """Route (a): capture labels -> the rig's marker sites of the same name.

    A label matches a site exactly or, failing that, by its part after the last ``:``
    (``"Actor1:ULip_C"`` -> ``"ULip_C"``).

    Parameters
    ----------
    labels : sequence of str, length n_markers
    rig : Rig
    strict : bool
        Raise instead of warning when some labels name no site.

    Returns
    -------
    Embedding (``method="labels"``, no similarity)

    Raises
    ------
    CaptureError
        Duplicate labels, two labels naming one site, no label matching at all (the message
        shows a few labels of each side), or unknown labels when ``strict``.
    """
    labels = _unique_labels(labels)
    site_of = {name: i for i, name in enumerate(rig.sites.labels)}
    if not site_of:
        raise CaptureError("the rig has no marker sites to match labels to; use dense 'v<index>' labels "
                           "or the closest-point route (method='closest')")
    markers, sites, unknown = [], [], []
    for m, label in enumerate(labels):
        site = site_of.get(label, site_of.get(bare_label(label)))
        if site is None:
            unknown.append(label)
        else:
            markers.append(m)
            sites.append(site)
    if not markers:
        raise CaptureError(f"no capture label matches a marker site of the rig: capture labels "
                           f"{shown(labels)}; rig sites {shown(rig.sites.labels)}")
    sites = np.asarray(sites)
    if len(np.unique(sites)) != len(sites):
        clash = [rig.sites.labels[s] for s in np.unique(sites) if (sites == s).sum() > 1][0]
        both = [labels[m] for m, s in zip(markers, sites) if rig.sites.labels[s] == clash]
        raise CaptureError(f"capture labels {' and '.join(map(repr, both))} both name rig site {clash!r}")
    _ignored(unknown, "without a rig site", strict)
    return Embedding(np.asarray(markers, dtype=np.int64), tuple(labels[m] for m in markers),
                     rig.sites.faces[sites], rig.sites.bary[sites], "labels")


def match_columns(capture_labels, labels, *, what: str = "the mapper") -> np.ndarray:
    """(n,) int64: the capture column of each of ``labels``, -1 where the capture lacks it.

    A capture label matches exactly or by its part after the last ``:``. Warns
    (:class:`CorrespondenceWarning`) about capture labels that match none of ``labels`` and
    about ``labels`` the capture lacks; raises :class:`CaptureError` when nothing matches.
    """
    labels = tuple(labels)
    where = {label: i for i, label in enumerate(labels)}
    cols = np.full(len(labels), -1, dtype=np.int64)
    unknown = []
    for c, label in enumerate(capture_labels):
        i = where.get(label, where.get(bare_label(label)))
        if i is None:
            unknown.append(label)
        elif cols[i] >= 0:
            raise CaptureError(f"capture labels {capture_labels[cols[i]]!r} and {label!r} both name marker "
                               f"{labels[i]!r}")
        else:
            cols[i] = c
    if (cols < 0).all():
        raise CaptureError(f"no capture label matches a marker {what} knows: capture labels "
                           f"{shown(capture_labels)}; expected {shown(labels)}")
    if unknown:
        warnings.warn(f"capture markers {what} does not know are ignored: {shown(unknown)}",
                      CorrespondenceWarning, stacklevel=3)
    missing = [labels[i] for i in np.flatnonzero(cols < 0)]
    if missing:
        warnings.warn(f"markers missing from the capture are treated as never seen: {shown(missing)}",
                      CorrespondenceWarning, stacklevel=3)
    return cols


def gather(capture, labels, units: str, *, what: str = "the mapper") -> np.ndarray:
    """(n_frames, len(labels), 3) positions of ``labels`` in ``units``, NaN where unseen or missing."""
    cols = match_columns(capture.labels, labels, what=what)
    X = np.full((capture.n_frames, len(cols), 3), np.nan)
    X[:, cols >= 0] = capture.points[:, cols[cols >= 0]]
    return convert_units(X, capture.units, units)
