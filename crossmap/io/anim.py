"""Maya ``.anim`` (animImportExport v1.1, ASCII): one blendShape weight curve per control.

Maya's bundled ``animImportExport`` plug-in reads these files onto the selected blendShape node
(File > Import with the ``animImport`` type). The file is the devkit writer's grammar::

    animVersion 1.1;
    mayaVersion 2024;
    timeUnit film;
    linearUnit cm;
    angularUnit deg;
    startTime 0;
    endTime 9.6;
    anim weight.jawOpen jawOpen blendShape1 0 0 0;
    animData {
      input time;
      output unitless;
      weighted 0;
      preInfinity constant;
      postInfinity constant;
      keys {
        0 0 linear linear 1 1 0;
        0.4 0.12 linear linear 1 1 0;
      }
    }

Key times are in frames of the file's Maya time unit, by default the one whose rate is the curves'
(:func:`time_unit_for`: 24 fps ``film``, 25 ``pal``, 30 ``ntsc``, 48 ``show``, 50 ``palf``, 60
``ntscf``, 15 ``game``), so every key sits on a whole Maya frame; a rate Maya has no unit for
keys every few frames of a finer unit when one is a multiple of it (12 fps: every other ``film``
frame, 100 fps: every 10 ``millisec``), else stays at its own times in ``film`` frames (120 fps:
0.2 apart). Another ``time_unit`` plays the take at its own speed in that unit's scene (60 fps
written as ``film`` has keys 0.4 frames apart).
Values are written with the shortest digits that read back as the same float64, never in
exponent notation. The header always carries ``timeUnit`` (the devkit writer leaves it out for
a single-key take, and Maya would then read the keys in the scene's unit).

Writing only: a Maya file with spline or auto tangents needs Maya's own evaluator to be read
back as frames, which crossmap does not reimplement.
"""

from __future__ import annotations

import re

import numpy as np

from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError
from crossmap.io.keyframes import check_tolerance, reduce_keyframes
from crossmap.validation import check_curves_not_empty
from crossmap.io.registry import register_format

__all__ = ["save_anim", "time_unit_for", "TIME_UNITS", "TANGENTS", "format_number"]

#: Maya time unit -> frames per second (Maya's ``ntsc`` is 30, not 29.97)
TIME_UNITS = {"game": 15.0, "film": 24.0, "pal": 25.0, "ntsc": 30.0, "show": 48.0, "palf": 50.0,
              "ntscf": 60.0, "hour": 1 / 3600, "min": 1 / 60, "sec": 1.0, "millisec": 1000.0}

#: Tangent types a key may carry without angle/weight pairs (``fixed`` needs them; not written).
TANGENTS = ("linear", "flat", "step", "stepnext", "spline", "clamped", "plateau", "auto", "global")

#: The units a default is picked among, finest last: frame rates of film and video, then milliseconds.
_FRAME_UNITS = ("game", "film", "pal", "ntsc", "show", "palf", "ntscf", "millisec")

_ALIAS = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_NODE = re.compile(r"[A-Za-z_:|][A-Za-z0-9_:|]*\Z")


def format_number(x: float) -> str:
    """The shortest positional decimal that reads back as the same float64 (``-0`` as ``0``)."""
    return np.format_float_positional(float(x) + 0.0, unique=True, trim="-")


def time_unit_for(fps: float) -> str:
    """The Maya time unit in which frames at ``fps`` fall on whole frames: the unit of that rate,
    else the coarsest unit whose rate is a whole multiple of ``fps``, else ``film``."""
    for unit in _FRAME_UNITS:
        ratio = TIME_UNITS[unit] / fps
        if abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1:
            return unit
    return "film"


def _check_options(curves: Curves, node: str, time_unit: str, in_tangent: str, out_tangent: str,
                   reduce) -> None:
    check_curves_not_empty(curves, "anim")
    if time_unit not in TIME_UNITS:
        raise CrossmapError(f"time_unit must be one of {', '.join(TIME_UNITS)}; got {time_unit!r}")
    for what, tangent in (("in_tangent", in_tangent), ("out_tangent", out_tangent)):
        if tangent not in TANGENTS:
            raise CrossmapError(f"{what} must be one of {', '.join(TANGENTS)}; got {tangent!r}")
    if not (isinstance(node, str) and _NODE.match(node)):
        raise CrossmapError(f"node must be a Maya node name (letters, digits, _ : |), got {node!r}")
    bad = [n for n in curves.controls if not _ALIAS.match(n)]
    if bad:
        raise CrossmapError(f"control names that are not Maya attribute names (letters, digits, _; "
                            f"not starting with a digit): {', '.join(map(repr, bad))}")
    if reduce is not None:
        check_tolerance(reduce)
        if (in_tangent, out_tangent) != ("linear", "linear"):
            raise CrossmapError("reduce= keeps the keys a linear interpolation needs; it requires "
                                f"linear tangents, got in_tangent={in_tangent!r}, out_tangent={out_tangent!r}")


def save_anim(curves: Curves, stream, *, node: str = "blendShape1", time_unit: str | None = None,
              start_frame: float | None = None, in_tangent: str = "linear", out_tangent: str = "linear",
              maya_version: str = "2024", reduce: float | None = None) -> None:
    """Write ``curves`` as a Maya ``.anim`` file to a text stream.

    Parameters
    ----------
    curves : Curves
        ``values (n_frames, n_controls)``; each control is a weight alias of ``node``.
    node : str
        The blendShape node the curves address (``anim weight.<control> <control> <node> ...``).
    time_unit : str, optional
        A Maya time unit (:data:`TIME_UNITS`); key times are in its frames. Default: the unit
        that puts every frame of the curves on a whole Maya frame (:func:`time_unit_for`).
    start_frame : float, optional
        The Maya frame of the first sample. By default a sample at ``t`` seconds lands on frame
        ``t x rate`` (a take starting at 0 s starts at frame 0).
    in_tangent, out_tangent : str
        Tangent types of every key (:data:`TANGENTS`).
    maya_version : str
        The header's ``mayaVersion`` (informational).
    reduce : float, optional
        Keep, per control, only the keys a linear interpolation needs to stay within this
        tolerance (weight units) of every frame (:func:`crossmap.io.keyframes.reduce_keyframes`).
    """
    if time_unit is None:
        time_unit = time_unit_for(curves.fps)
    _check_options(curves, node, time_unit, in_tangent, out_tangent, reduce)
    rate = TIME_UNITS[time_unit]
    first = curves.start * rate if start_frame is None else float(start_frame)
    # multiply before dividing: 60 fps in film gives 0.4, 0.8, 1.2 exactly as decimals
    frames = first + np.arange(curves.n_frames) * rate / curves.fps
    out = ["animVersion 1.1;", f"mayaVersion {maya_version};", f"timeUnit {time_unit};", "linearUnit cm;",
           "angularUnit deg;", f"startTime {format_number(frames[0])};", f"endTime {format_number(frames[-1])};"]
    tangents = f"{in_tangent} {out_tangent} 1 1 0;"
    for k, name in enumerate(curves.controls):
        y = curves.values[:, k]
        keep = reduce_keyframes(frames, y, reduce) if reduce is not None else np.arange(len(y))
        out += [f"anim weight.{name} {name} {node} 0 0 {k};", "animData {", "  input time;",
                "  output unitless;", "  weighted 0;", "  preInfinity constant;", "  postInfinity constant;",
                "  keys {"]
        out += [f"    {format_number(frames[i])} {format_number(y[i])} {tangents}" for i in keep]
        out += ["  }", "}"]
    stream.write("\n".join(out) + "\n")


register_format("anim", [".anim"], save={Curves: save_anim}, binary=False)
