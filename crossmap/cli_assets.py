"""The ``crossmap rig`` and ``crossmap capture`` command groups: inspect a rig, a capture or a
curves file, convert any of them to another format the library writes.

:mod:`crossmap.cli` adds them to its parser with :func:`add_rig_commands` and
:func:`add_capture_commands`; the conventions (exit 2 and one line for bad input, ``-`` for
stdout, never writing over an input) are the other commands'.
"""

from __future__ import annotations

import os
import sys

from crossmap.cli_options import add_units_option, add_writer_options, check_outputs, print_summary
from crossmap.errors import CrossmapError

__all__ = ["add_rig_commands", "add_capture_commands"]


def _units(args) -> dict:
    """The ``units=`` option for the readers, when ``--units`` was given."""
    return {"units": args.units} if getattr(args, "units", None) else {}


def _check_stdout(out: str, fmt) -> None:
    """Binary formats go to stdout only when it is piped or redirected, never onto a terminal."""
    if out == "-" and fmt.binary and sys.stdout.isatty():
        raise CrossmapError(f"-: the {fmt.name} format is binary; redirect stdout to a file or a pipe, or give a "
                            "file name")


def _cmd_rig_info(args) -> None:
    from crossmap.describe import describe
    from crossmap.io import load_rig

    print_summary(describe(load_rig(args.path, **_units(args))), args.json, f"rig {args.path}")


def _cmd_rig_convert(args) -> None:
    from crossmap.core.rig import Rig
    from crossmap.io import load_rig, output_format, save

    _check_stdout(args.output, output_format(Rig, args.output, format=args.format))
    check_outputs([args.output], [("the input rig", args.input)])
    save(load_rig(args.input, **_units(args)), args.output, **({"format": args.format} if args.format else {}))
    if args.output != "-":
        print(f"wrote {args.output}", file=sys.stderr)


def _cmd_capture_info(args) -> None:
    from crossmap.core.capture import Capture
    from crossmap.core.curves import Curves
    from crossmap.describe import describe
    from crossmap.io import load_as

    obj = load_as(args.path, Capture, Curves, what="capture or curves", **_units(args))
    if args.up != "y":
        if not isinstance(obj, Capture):
            raise CrossmapError(f"{args.path}: --up applies to marker captures, not curves")
        obj = obj.to_y_up(args.up)
    info = describe(obj)
    if args.json or not isinstance(obj, Capture):
        print_summary(info, args.json, f"{type(obj).__name__.lower()} {args.path}")
        return
    markers = info.pop("markers")
    print_summary(info, False, f"capture {args.path}")
    gappy = [m for m in markers if m["missing_frames"]]
    print(f"  {'gaps':18s} " + ("none: every marker seen in every frame" if not gappy else
                                f"{len(gappy)} of {len(markers)} markers (missing frames, gaps, longest gap):"))
    for m in gappy:
        print(f"    {m['label']:20s} {m['missing_frames']:6d} {m['gaps']:5d} {m['longest_gap']:6d}")


#: writer flags of curves files, which a capture's writers do not take
_CURVES_FLAGS = ("reduce", "time_unit", "node", "rig")


def _cmd_capture_convert(args) -> None:
    from crossmap.core.capture import Capture
    from crossmap.core.curves import Curves
    from crossmap.errors import CaptureError
    from crossmap.io import curves_options, load_as, load_rig, output_format, save, writer_options

    if args.output != "-" and os.path.isdir(args.output):
        example = os.path.join(args.output, os.path.basename(args.input))
        raise CrossmapError(f"{args.output}: is a folder; give the file to write (e.g. {example})")
    obj = load_as(args.input, Capture, Curves, what="capture or curves", **_units(args))
    if isinstance(obj, Curves):
        if args.up != "y":
            raise CrossmapError(f"{args.input}: --up applies to marker captures, not curves")
        fmt = output_format(Curves, args.output, format=args.format)
        if args.rig and "rig" not in writer_options(Curves, args.output, format=args.format)[0]:
            raise CrossmapError(f"{args.output}: --rig applies to curves written as .glb or .gltf, not the {fmt.name} "
                                "format")
        options = curves_options(args.output, format=args.format, rig=load_rig(args.rig) if args.rig else None,
                                 reduce=args.reduce, time_unit=args.time_unit, node=args.node)
    else:
        given = [f"--{k.replace('_', '-')}" for k in _CURVES_FLAGS if getattr(args, k) is not None]
        if given:
            raise CrossmapError(f"{args.input}: {', '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to curves "
                                "files, not a capture")
        fmt = output_format(Capture, args.output, format=args.format)
        obj, options = obj.to_y_up(args.up), {} if args.format is None else {"format": args.format}
    _check_stdout(args.output, fmt)
    check_outputs([args.output], [("the input file", args.input), ("--rig", args.rig)])
    try:
        save(obj, args.output, **options)
    except CaptureError as e:  # the capture is not one the format holds (a tracker's landmarks, in order)
        raise CaptureError(f"{args.output}: {e}") from None
    if args.output != "-":
        print(f"wrote {args.output}", file=sys.stderr)


def add_rig_commands(sub) -> None:
    """``crossmap rig info`` and ``crossmap rig convert``, on the parser's sub-command group ``sub``."""
    rig = sub.add_parser("rig", help="inspect and convert rigs").add_subparsers(dest="rig_command", required=True)
    p = rig.add_parser("info", help="counts, controls, ranges, bounds, sites of a rig")
    p.add_argument("path", help="OBJ rig folder, .glb/.gltf or .npz")
    p.add_argument("--json", action="store_true", help="print JSON")
    add_units_option(p, "rig")
    p.set_defaults(func=_cmd_rig_info)
    p = rig.add_parser("convert", help="write a rig in another format (OBJ folder, .glb, .gltf, .npz)")
    p.add_argument("input", help="OBJ rig folder, .glb/.gltf or .npz")
    p.add_argument("output", help="output path; no suffix writes an OBJ folder, - writes to stdout (with --format)")
    p.add_argument("--format", help="format name when the suffix does not say (glb, gltf, npz)")
    add_units_option(p, "input rig")
    p.set_defaults(func=_cmd_rig_convert)


def add_capture_commands(sub) -> None:
    """``crossmap capture info`` and ``crossmap capture convert``, on the parser's sub-command group ``sub``."""
    cap = sub.add_parser("capture", help="inspect and convert capture files").add_subparsers(
        dest="capture_command", required=True)
    p = cap.add_parser("info", help="frames, markers, rate, units, gaps of a capture file")
    p.add_argument("path", help=".c3d, .trc, .csv (Live Link Face, curves or OpenFace), .npz or .json (MediaPipe)")
    p.add_argument("--json", action="store_true", help="print JSON")
    add_units_option(p, "capture")
    p.add_argument("--up", choices=("y", "z"), default="y",
                   help="the capture volume's vertical axis (Vicon C3D files are z-up; default y): "
                        "the bounds are printed y-up")
    p.set_defaults(func=_cmd_capture_info)
    p = cap.add_parser("convert", help="write a capture or curves file in another format",
                       description="Write a capture (C3D, TRC, crossmap NPZ, MediaPipe .npz/.json, OpenFace "
                                   ".csv) or a curves file (.csv, .livelink.csv, .npz, .json, .anim, .glb, .gltf) "
                                   "in another format the library writes; the output's suffix picks it, or "
                                   "--format. Captures are written y-up, in the input's units.")
    p.add_argument("input", help="capture or curves file")
    p.add_argument("output", help="output path; - writes to stdout (with --format)")
    add_writer_options(p, "captures: c3d, trc, npz, mediapipe-npz, mediapipe-json, openface; curves: ")
    p.add_argument("--rig", help="curves to .glb/.gltf: the rig whose mesh and morph targets the file embeds")
    add_units_option(p, "input capture")
    p.add_argument("--up", choices=("y", "z"), default="y",
                   help="the input capture volume's vertical axis (Vicon C3D files are z-up; default y): "
                        "the output is written y-up")
    p.set_defaults(func=_cmd_capture_convert)
