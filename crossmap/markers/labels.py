"""Which capture marker is which: labels matched to the names a rig (or a fitted mapper) knows.

One label rule for every route (:class:`LabelLookup`): a capture label names a marker exactly,
else by its part after the last ``:`` (:func:`bare_label`: Vicon writes ``Subject:ULip_C``), else
by that part without case, underscores, hyphens, dots or spaces (:func:`label_key`: a studio's
``ULIPC`` is ``ULip_C``) when only one of the names spells it so. Names a rule cannot reach go
through a label map (:mod:`crossmap.markers.labelmap`). :func:`match_labels` embeds labelled
markers on the rig's marker sites; :func:`match_columns` and :func:`gather` find a fitted
mapper's markers in a new capture. Labels that match nothing are ignored with one
:class:`~crossmap.errors.CorrespondenceWarning` (or an error when ``strict``), and so are the
known markers the capture lacks (:func:`warn_missing`, the same words on every route); when
nothing matches at all, the error shows a few labels of each side.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence

import numpy as np

from crossmap.errors import CaptureError, CorrespondenceWarning
from crossmap.markers.embedding import Embedding
from crossmap.validation import convert_units, shown

__all__ = ["bare_label", "label_key", "LabelLookup", "match_labels", "match_columns", "gather", "warn_missing",
           "LABEL_MAP_HINT", "NO_MATCH_HINT"]

#: What to do when no capture label names a marker a mapper knows (the end of such errors).
LABEL_MAP_HINT = "rename them with a label map (studio label -> site: --labels MAP.json, crossmap.relabel)"
#: ... and when none names a rig site, where closest points may stand in for labels.
NO_MATCH_HINT = (f"{LABEL_MAP_HINT}, or ask for closest-point matching "
                 "(--correspondence closest, correspondence='closest')")

_SEPARATORS = re.compile(r"[\s_.\-]+")


def bare_label(label: str) -> str:
    """A capture label without its ``Subject:`` namespace (the part after the last ``:``)."""
    return label.rsplit(":", 1)[-1]


def label_key(label: str) -> str:
    """The spelling-free form of a label: :func:`bare_label`, case-folded, without underscores,
    hyphens, dots and spaces (``"Actor1:ULip_C"``, ``"ULIPC"`` and ``"ulip-c"`` are ``"ulipc"``)."""
    return _SEPARATORS.sub("", bare_label(label)).casefold()


class LabelLookup:
    """The one label rule: which of ``names`` a capture label names, or None.

    A label matches a name exactly, else by :func:`bare_label`, else by :func:`label_key` when
    exactly one of ``names`` has that key (two names spelled alike are reached only exactly).

    Parameters
    ----------
    names : sequence of str
        The names known (a rig's sites, a mapper's markers), unique.
    """

    def __init__(self, names: Sequence[str]):
        self.names = tuple(names)
        self._exact = {name: i for i, name in enumerate(self.names)}
        keys: dict[str, list[int]] = {}
        for i, name in enumerate(self.names):
            keys.setdefault(label_key(name), []).append(i)
        self._key = {k: v[0] for k, v in keys.items() if len(v) == 1}

    def __call__(self, label: str) -> int | None:
        """Index in ``names`` of the name ``label`` names, or None."""
        for found in (self._exact.get(label), self._exact.get(bare_label(label)), self._key.get(label_key(label))):
            if found is not None:
                return found
        return None

    def matches_any(self, labels: Sequence[str]) -> bool:
        """Whether some of ``labels`` names one of the names."""
        return any(self(label) is not None for label in labels)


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


def warn_missing(missing: Sequence[str], n_known: int, what: str) -> None:
    """One warning naming the markers ``what`` knows (``"the rig"``, ``"the mapper"``) that the
    capture lacks: they are left out of the fit, which then leans on the others."""
    if missing:
        warnings.warn(f"{len(missing)} of the {n_known} marker sites {what} knows are missing from the capture "
                      f"and left out of the fit: {shown(missing)}", CorrespondenceWarning, stacklevel=3)


def match_labels(labels: Sequence[str], rig, *, strict: bool = False) -> Embedding:
    """Route (a): capture labels -> the rig's marker sites of the same name (:class:`LabelLookup`).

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

    Warns
    -----
    CorrespondenceWarning
        Labels naming no site, and sites no label names (:func:`warn_missing`).
    """
    labels = _unique_labels(labels)
    if not len(rig.sites):
        raise CaptureError("the rig has no marker sites to match labels to; use dense 'v<index>' labels "
                           "or the closest-point route (method='closest')")
    lookup = LabelLookup(rig.sites.labels)
    markers, sites, unknown = [], [], []
    for m, label in enumerate(labels):
        site = lookup(label)
        if site is None:
            unknown.append(label)
        else:
            markers.append(m)
            sites.append(site)
    if not markers:
        raise CaptureError(f"no capture label matches a marker site of the rig: capture labels "
                           f"{shown(labels)}; rig sites {shown(rig.sites.labels)}; {NO_MATCH_HINT}")
    sites = np.asarray(sites)
    if len(np.unique(sites)) != len(sites):
        clash = [rig.sites.labels[s] for s in np.unique(sites) if (sites == s).sum() > 1][0]
        both = [labels[m] for m, s in zip(markers, sites) if rig.sites.labels[s] == clash]
        raise CaptureError(f"capture labels {' and '.join(map(repr, both))} both name rig site {clash!r}")
    _ignored(unknown, "without a rig site", strict)
    named = set(sites.tolist())
    warn_missing([name for i, name in enumerate(rig.sites.labels) if i not in named], len(rig.sites), "the rig")
    return Embedding(np.asarray(markers, dtype=np.int64), tuple(labels[m] for m in markers),
                     rig.sites.faces[sites], rig.sites.bary[sites], "labels")


def match_columns(capture_labels, labels, *, what: str = "the mapper", unknown: bool = True) -> np.ndarray:
    """(n,) int64: the capture column of each of ``labels``, -1 where the capture lacks it.

    Capture labels match by :class:`LabelLookup`. Warns (:class:`CorrespondenceWarning`) about
    capture labels that match none of ``labels`` (unless ``unknown`` is False: the caller has said
    so already) and about ``labels`` the capture lacks (:func:`warn_missing`); raises
    :class:`CaptureError` when nothing matches.
    """
    labels = tuple(labels)
    lookup = LabelLookup(labels)
    cols = np.full(len(labels), -1, dtype=np.int64)
    ignored = []
    for c, label in enumerate(capture_labels):
        i = lookup(label)
        if i is None:
            ignored.append(label)
        elif cols[i] >= 0:
            raise CaptureError(f"capture labels {capture_labels[cols[i]]!r} and {label!r} both name marker "
                               f"{labels[i]!r}")
        else:
            cols[i] = c
    if (cols < 0).all():
        raise CaptureError(f"no capture label matches a marker {what} knows: capture labels "
                           f"{shown(capture_labels)}; expected {shown(labels)}; {LABEL_MAP_HINT}")
    if ignored and unknown:
        warnings.warn(f"capture markers {what} does not know are ignored: {shown(ignored)}",
                      CorrespondenceWarning, stacklevel=3)
    warn_missing([labels[i] for i in np.flatnonzero(cols < 0)], len(labels), what)
    return cols


def gather(capture, labels, units: str, *, what: str = "the mapper", unknown: bool = True) -> np.ndarray:
    """(n_frames, len(labels), 3) positions of ``labels`` in ``units``, NaN where unseen or missing
    (``what`` and ``unknown`` as :func:`match_columns` takes them)."""
    cols = match_columns(capture.labels, labels, what=what, unknown=unknown)
    X = np.full((capture.n_frames, len(cols), 3), np.nan)
    X[:, cols >= 0] = capture.points[:, cols[cols >= 0]]
    return convert_units(X, capture.units, units)
