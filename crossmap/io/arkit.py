"""ARKit blend-shape names and their rig-style spellings.

ARKit (and Live Link Face) say ``mouthSmileLeft``; rigs such as ICT-FaceKit and ours say
``mouthSmile_L``. A rig control without a side (``mouthUpperUp``) stands for both sides.
"""

from __future__ import annotations

__all__ = ["ARKIT_NAMES", "arkit_to_rig", "rig_to_arkit"]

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
