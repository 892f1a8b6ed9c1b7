"""The ``crossmap`` command line: a thin layer over the library.

Bad input ends with exit code 2 and one line on stderr, never a traceback.

Examples::

    crossmap characters --out meshes
    crossmap rig info meshes/actor
    crossmap rig info ../shared/external/ict-facekit --json
    crossmap capture info take.c3d
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from .errors import CrossmapError

__all__ = ["main", "run", "parser_from_doc"]


def rig_info(rig) -> dict:
    """The summary ``crossmap rig info`` prints, as a JSON-ready dict."""
    lo, hi = rig.bounds
    return {
        "n_verts": rig.n_verts, "n_faces": len(rig.F), "corners_per_face": int(rig.F.shape[1]),
        "n_controls": rig.n_controls, "units": rig.units,
        "controls": [{"name": n, "range": [float(a), float(b)]} for n, (a, b) in zip(rig.names, rig.ranges)],
        "bounds": {"min": lo.tolist(), "max": hi.tolist()},
        "n_sites": len(rig.sites), "regions": {k: len(v) for k, v in rig.regions.items()},
    }


def capture_info(capture) -> dict:
    """The summary ``crossmap capture info`` prints."""
    gaps = np.isnan(capture.points).any(axis=2)
    return {
        "n_frames": capture.n_frames, "n_markers": capture.n_markers, "fps": capture.fps,
        "duration_s": capture.duration, "units": capture.units, "labels": list(capture.labels),
        "gap_fraction": float(gaps.mean()) if gaps.size else 0.0,
    }


def curves_info(curves) -> dict:
    return {"n_frames": curves.n_frames, "n_controls": curves.n_controls, "fps": curves.fps,
            "duration_s": curves.duration, "controls": list(curves.names)}


def _print(info: dict, as_json: bool, title: str) -> None:
    if as_json:
        print(json.dumps(info, indent=1))
        return
    print(title)
    for key, value in info.items():
        if key == "controls" and value and isinstance(value[0], dict):
            value = ", ".join(f"{c['name']}[{c['range'][0]:g},{c['range'][1]:g}]" for c in value)
        elif isinstance(value, list):
            value = ", ".join(map(str, value))
        elif isinstance(value, dict):
            value = "  ".join(f"{k}={v}" for k, v in value.items())
        print(f"  {key:18s} {value}")


def _cmd_characters(args) -> None:
    from .characters import build_all

    build_all(args.out, args.only, preview=not args.no_preview)


def _cmd_rig_info(args) -> None:
    from .io import load_rig

    _print(rig_info(load_rig(args.path)), args.json, f"rig {args.path}")


def _cmd_capture_info(args) -> None:
    from .capture import Capture
    from .curves import Curves
    from .io import load_as

    obj = load_as(args.path, Capture, Curves)
    info = capture_info(obj) if isinstance(obj, Capture) else curves_info(obj)
    _print(info, args.json, f"{type(obj).__name__.lower()} {args.path}")


def parser_from_doc(prog: str, doc: str) -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """A parser whose description is the module docstring's first line and whose epilog is its
    ``Examples::`` block, and its sub-command group."""
    parser = argparse.ArgumentParser(prog=prog, description=doc.split("\n")[0],
                                     epilog="examples:" + doc.split("Examples::")[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser, parser.add_subparsers(dest="command", required=True)


def build_parser() -> argparse.ArgumentParser:
    parser, sub = parser_from_doc("crossmap", __doc__)

    from .characters import CHARACTERS

    p = sub.add_parser("characters", help="build the procedural characters (OBJ folders + previews)")
    p.add_argument("--out", default="meshes", help="output folder (default: meshes)")
    p.add_argument("--only", nargs="*", choices=sorted(CHARACTERS), help="build only these")
    p.add_argument("--no-preview", action="store_true", help="skip the preview renders")
    p.set_defaults(func=_cmd_characters)

    rig = sub.add_parser("rig", help="inspect rigs").add_subparsers(dest="rig_command", required=True)
    p = rig.add_parser("info", help="counts, controls, ranges, bounds, sites of a rig")
    p.add_argument("path", help="OBJ rig folder, .glb/.gltf or .npz")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_rig_info)

    cap = sub.add_parser("capture", help="inspect capture files").add_subparsers(
        dest="capture_command", required=True)
    p = cap.add_parser("info", help="frames, markers, rate, units, gaps of a capture file")
    p.add_argument("path", help=".c3d, .trc, .csv (Live Link Face or curves) or .npz")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_capture_info)
    return parser


def run(func, args, prog: str) -> int:
    """Call ``func(args)``; bad input becomes one line on stderr and exit code 2."""
    try:
        func(args)
    except CrossmapError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`, which stopped reading: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return run(args.func, args, "crossmap")


if __name__ == "__main__":
    raise SystemExit(main())
