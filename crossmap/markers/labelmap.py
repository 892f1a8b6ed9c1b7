"""Label maps: a studio's marker names turned into the names a rig (or a mapper) knows.

A label map file is a JSON object, capture label -> marker site::

    {"UPPER_LIP_MID": "ULip_C", "LOWER_LIP_MID": "LLip_C", "MOUTH_CORNER_LEFT": "Corner_L"}

:func:`relabel` renames a capture's markers by it before any matching, so every route (and
training, and key-face proposals) sees the rig's names. A map key finds its capture label by the
same rule the matchers use (:class:`crossmap.markers.labels.LabelLookup`: exactly, without a
``Subject:`` namespace, or without case and separators), so one map serves every take of a
session. A map may name markers a capture lacks (one map for a studio's whole marker set).

A landmark file (:func:`read_landmarks`, ``--anchors``) is the same kind of JSON object, capture
label -> rig vertex index: the anchors of closest-point matching.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping

from crossmap.core.capture import Capture
from crossmap.errors import CaptureError, CorrespondenceWarning, FormatError
from crossmap.markers.labels import LabelLookup
from crossmap.validation import read_json_object, shown

__all__ = ["read_label_map", "read_landmarks", "relabel"]


def read_label_map(path: str | os.PathLike) -> dict[str, str]:
    """The label map in a JSON file: ``{capture label: marker site}``, every error naming the file."""
    data = read_json_object(path)
    if not data:
        raise FormatError(path, "the label map is empty; expected {\"studio label\": \"site\", ...}")
    bad = [k for k, v in data.items() if not isinstance(v, str) or not v.strip()]
    if bad:
        raise FormatError(path, f"a label map maps capture labels to site names (strings); not so for {shown(bad)}")
    return {str(k): v.strip() for k, v in data.items()}


def read_landmarks(path: str | os.PathLike) -> dict[str, int]:
    """The landmarks in a JSON file: ``{capture label: rig vertex index}``, every error naming the file."""
    data = read_json_object(path)
    bad = [k for k, v in data.items() if isinstance(v, bool) or not isinstance(v, int) or v < 0]
    if not data or bad:
        raise FormatError(path, "landmarks map capture labels to rig vertex indices (whole numbers >= 0)"
                                + (f"; not so for {shown(bad)}" if bad else "; the file names none"))
    return {str(k): int(v) for k, v in data.items()}


def relabel(capture: Capture, mapping: Mapping[str, str]) -> Capture:
    """``capture`` with its markers renamed by ``mapping`` (capture label -> site name).

    Parameters
    ----------
    capture : Capture
    mapping : mapping of str to str
        Map keys find capture labels by :class:`~crossmap.markers.labels.LabelLookup`; labels
        the map does not name keep theirs.

    Returns
    -------
    Capture with the same points and the new labels.

    Raises
    ------
    CaptureError
        A rename onto a label the capture has already, or two labels renamed alike.

    Warns
    -----
    CorrespondenceWarning
        The map names none of the capture's markers (it was made for another marker set).
    """
    keys = list(mapping)
    lookup = LabelLookup(keys)
    labels, renamed = [], 0
    for label in capture.labels:
        k = lookup(label)
        labels.append(label if k is None else str(mapping[keys[k]]))
        renamed += k is not None
    if not renamed:
        warnings.warn(f"the label map names none of the capture's markers (capture labels {shown(capture.labels)}; "
                      f"map labels {shown(keys)})", CorrespondenceWarning, stacklevel=2)
        return capture
    seen: dict[str, str] = {}
    for old, new in zip(capture.labels, labels):
        if new in seen:
            raise CaptureError(f"the label map makes capture labels {seen[new]!r} and {old!r} both {new!r}")
        seen[new] = old
    return Capture(capture.points, labels, capture.fps, capture.units, capture.start)
