"""The ``crossmap`` command line: a thin layer over the library.

Bad input ends with exit code 2 and one line on stderr, never a traceback; warnings are one line
too. ``--out -`` writes to stdout where a command writes one file.

Examples::

    crossmap characters --out meshes
    crossmap rig info meshes/actor
    crossmap rig info ../shared/external/ict-facekit --json
    crossmap rig convert meshes/actor actor.glb
    crossmap rig info blender_export/ --units m
    crossmap capture info take.c3d --up z
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import warnings

from .errors import CrossmapError, FileAccessError

__all__ = ["main", "run", "parser_from_doc", "print_summary", "add_units_option"]

UNIT_CHOICES = ("mm", "cm", "m")


def print_summary(info: dict, as_json: bool, title: str) -> None:
    """Print a :func:`crossmap.describe.describe` summary as JSON or as aligned text."""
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

    for name, rig in build_all(args.out, args.only, preview=not args.no_preview).items():
        print(f"{name}: {rig.n_verts} vertices, {len(rig.F)} faces, {rig.n_controls} controls "
              f"-> {os.path.join(args.out, name)}")


def _cmd_rig_info(args) -> None:
    from .describe import describe
    from .io import load_rig

    print_summary(describe(load_rig(args.path, **_units(args))), args.json, f"rig {args.path}")


def _cmd_rig_convert(args) -> None:
    from .io import load_rig, save

    save(load_rig(args.input, **_units(args)), args.output, **({"format": args.format} if args.format else {}))
    if args.output != "-":
        print(f"wrote {args.output}", file=sys.stderr)


def _cmd_capture_info(args) -> None:
    from .capture import Capture
    from .curves import Curves
    from .describe import describe
    from .io import load_as

    obj = load_as(args.path, Capture, Curves, **_units(args))
    if args.up != "y":
        if not isinstance(obj, Capture):
            raise CrossmapError(f"{args.path}: --up applies to marker captures, not curves")
        obj = obj.to_y_up(args.up)
    print_summary(describe(obj), args.json, f"{type(obj).__name__.lower()} {args.path}")


def _units(args) -> dict:
    """The ``units=`` option for the readers, when ``--units`` was given."""
    return {"units": args.units} if getattr(args, "units", None) else {}


def add_units_option(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--units", choices=UNIT_CHOICES,
                        help=f"the units the {what}'s numbers are in, overriding what the file says "
                             "(an OBJ folder without rig.json is read as cm otherwise)")


def parser_from_doc(prog: str, doc: str, version: str) -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """A parser whose description is the module docstring's first line and whose epilog is its
    ``Examples::`` block (when it has one), with ``--version``, and its sub-command group."""
    _, has_examples, examples = doc.partition("Examples::")
    parser = argparse.ArgumentParser(prog=prog, description=doc.strip().split("\n")[0],
                                     epilog="examples:" + examples if has_examples else None,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"{prog} {version}")
    return parser, parser.add_subparsers(dest="command", required=True)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .characters import CHARACTERS

    parser, sub = parser_from_doc("crossmap", __doc__, __version__)

    p = sub.add_parser("characters", help="build the procedural characters (OBJ folders + previews)")
    p.add_argument("--out", default="meshes", help="output folder (default: meshes)")
    p.add_argument("--only", nargs="*", choices=sorted(CHARACTERS), help="build only these")
    p.add_argument("--no-preview", action="store_true", help="skip the preview renders")
    p.set_defaults(func=_cmd_characters)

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

    cap = sub.add_parser("capture", help="inspect capture files").add_subparsers(
        dest="capture_command", required=True)
    p = cap.add_parser("info", help="frames, markers, rate, units, gaps of a capture file")
    p.add_argument("path", help=".c3d, .trc, .csv (Live Link Face or curves) or .npz")
    p.add_argument("--json", action="store_true", help="print JSON")
    add_units_option(p, "capture")
    p.add_argument("--up", choices=("y", "z"), default="y",
                   help="the capture volume's vertical axis (Vicon C3D files are z-up; default y)")
    p.set_defaults(func=_cmd_capture_info)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised like KeyboardInterrupt so every ``finally`` and atomic write cleans up."""


def _terminate(signum, frame):
    raise Terminated()


def run(func, args, prog: str) -> int:
    """Call ``func(args)`` and return its exit code (None: 0); bad input becomes one line on stderr
    and exit code 2.

    Warnings print as one line; SIGTERM and Ctrl-C unwind like an error, so no temporary file or
    folder is left behind, and exit with the shell's codes (143, 130).
    """
    def one_line(message, category, filename, lineno, file=None, line=None):
        print(f"{prog}: warning: {message}", file=file or sys.stderr)

    previous = signal.signal(signal.SIGTERM, _terminate) if _main_thread() else None
    with warnings.catch_warnings():
        warnings.showwarning = one_line
        try:
            code = func(args)
        except CrossmapError as e:
            print(f"{prog}: error: {e}", file=sys.stderr)
            return 2
        except OSError as e:  # the library names paths itself; this is the safety net
            if isinstance(e, BrokenPipeError):  # output piped into e.g. `head`, which stopped reading
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 0
            print(f"{prog}: error: {FileAccessError.from_os_error(e.filename or '?', e, 'access')}",
                  file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"{prog}: interrupted", file=sys.stderr)
            return 130
        except Terminated:
            print(f"{prog}: terminated", file=sys.stderr)
            return 143
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
    return code or 0


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return run(args.func, args, "crossmap")


if __name__ == "__main__":
    raise SystemExit(main())
