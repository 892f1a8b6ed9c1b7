"""ARKit blend-shape names and their rig-style spellings.

ARKit (and Live Link Face) say ``mouthSmileLeft``; rigs such as ICT-FaceKit and ours say
``mouthSmile_L``. A rig control without a side (``mouthUpperUp``) stands for both sides.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from crossmap.core.curves import Curves
from crossmap.errors import CurvesError

__all__ = ["ARKIT_NAMES", "arkit_to_rig", "rig_to_arkit", "arkit_columns", "conform", "transfer"]

#: The 52 ARKit blend shapes, in Apple's (and Live Link Face's) column order.
ARKIT_NAMES = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight",
    "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight", "jawForward", "jawRight",
    "jawLeft", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthRight", "mouthLeft",
    "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft",
    "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight", "mouthRollLower", "mouthRollUpper",
    "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft",
    "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight", "browDownLeft", "browDownRight",
    "browInnerUp", "browOuterUpLeft", "browOuterUpRight", "cheekPuff", "cheekSquintLeft",
    "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
)


def arkit_to_rig(name: str) -> str:
    """``mouthSmileLeft`` -> ``mouthSmile_L``; names without a side are unchanged."""
    for side, tag in (("Left", "_L"), ("Right", "_R")):
        if name.endswith(side) and name not in ("mouthLeft", "mouthRight", "jawLeft", "jawRight"):
            return name[: -len(side)] + tag
    return name


def rig_to_arkit(name: str) -> str:
    """``mouthSmile_L`` -> ``mouthSmileLeft``; inverse of :func:`arkit_to_rig`."""
    for tag, side in (("_L", "Left"), ("_R", "Right")):
        if name.endswith(tag):
            return name[: -len(tag)] + side
    return name


def _sideless(name: str) -> str | None:
    return name[:-2] if name.endswith(("_L", "_R")) else None


def arkit_columns(curves: Curves) -> np.ndarray:
    """(n_frames, 52) values in ARKit order from curves named the ARKit or the rig way.

    A sideless rig control (``mouthUpperUp``) drives both of ARKit's sides.
    """
    by_name = {n: curves.values[:, k] for k, n in enumerate(curves.controls)}
    used, out = set(), np.zeros((curves.n_frames, len(ARKIT_NAMES)))
    for a, name in enumerate(ARKIT_NAMES):
        rig = arkit_to_rig(name)
        for candidate in (name, rig, _sideless(rig)):
            if candidate in by_name:
                out[:, a] = by_name[candidate]
                used.add(candidate)
                break
    unmapped = [n for n in curves.controls if n not in used]
    if unmapped:
        raise CurvesError(f"curves with no ARKit counterpart: {', '.join(unmapped)}")
    return out


def _column(have: dict, name: str):
    """The curve that drives rig control ``name`` among ``have`` (name -> values), or None: the same
    name, its ARKit spelling, or for a sideless control the mean of its two sides (spelt either way)."""
    if name in have:
        return have[name]
    if rig_to_arkit(name) in have:
        return have[rig_to_arkit(name)]
    for sides in ((name + "Left", name + "Right"), (name + "_L", name + "_R")):
        if all(s in have for s in sides):
            return 0.5 * (have[sides[0]] + have[sides[1]])
    return None


def conform(curves: Curves, names: Sequence[str]) -> Curves:
    """ARKit-named ``curves`` (as Live Link Face records them) renamed to a rig's ``names``.

    ``mouthSmile_L`` reads ``mouthSmileLeft``; a sideless ``mouthUpperUp`` reads the mean of
    both sides (the inverse of :func:`arkit_columns`). A name with no ARKit curve is an error.
    """
    have = {n: curves.values[:, k] for k, n in enumerate(curves.controls)}
    cols = [_column(have, name) for name in names]
    missing = [name for name, col in zip(names, cols) if col is None]
    if missing:
        raise CurvesError(f"no ARKit curve for control(s) {', '.join(missing)}")
    values = np.column_stack(cols) if cols else np.zeros((curves.n_frames, 0))
    return Curves(values, names, curves.fps, curves.start)


def transfer(curves: Curves, controls: Sequence[str]) -> Curves:
    """Curves of one ARKit-named rig for the ``controls`` (names) of another, those it can drive.

    A control reads the curve of its own name (or ARKit spelling), a one-sided control
    (``mouthUpperUp_L``, as ICT-FaceKit splits them) the sideless curve (``mouthUpperUp``), a
    sideless control the mean of both sides; the controls none of these reach are left out (a
    rig's weights are 0 there). The curves of a stylized character play on a realistic face so.
    """
    have = {n: curves.values[:, k] for k, n in enumerate(curves.controls)}
    picked = {}
    for name in controls:
        col = _column(have, name)
        col = have.get(_sideless(name)) if col is None and _sideless(name) else col
        if col is not None:
            picked[name] = col
    if not picked:
        raise CurvesError(f"none of the curves ({', '.join(curves.controls)}) drives a control of "
                          f"{', '.join(controls)}")
    return Curves(np.column_stack(list(picked.values())), list(picked), curves.fps, curves.start)
