"""Command-line options and checks the ``crossmap`` and ``dam`` commands share: units, batches,
the label map, the writer options (``--format``, ``--reduce``, ``--time-unit``, ``--node``), the
rule that no command writes over one of its own inputs, and how an ``info`` summary prints."""

from __future__ import annotations

import argparse
import json
import sys

from crossmap.errors import CrossmapError

__all__ = ["UNIT_CHOICES", "UP_HELP", "check_out_folder", "add_units_option", "add_capture_options", "add_solve_options",
           "add_batch_options", "add_labels_option", "add_writer_options", "check_outputs", "print_summary"]

UNIT_CHOICES = ("mm", "cm", "m")
#: what --up does, and where it changes nothing (a user who gives it on a z-up file asks why)
UP_HELP = ("the capture volume's vertical axis (Vicon C3D files are z-up; default y). The geometric "
           "route fits a similarity from the capture to the rig, which absorbs the axis: its curves are "
           "the same either way. It matters where captures must share one frame: a mapper (--mapper) "
           "applies to captures read with the --up it was trained with")


def check_out_folder(out: str) -> None:
    """Long work writes at the end: refuse an output whose folder is missing before doing it."""
    import os

    from crossmap.errors import FileAccessError

    if out != "-" and not os.path.isdir(os.path.dirname(os.path.realpath(out))):
        raise FileAccessError(out, "its folder does not exist")


def add_units_option(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--units", choices=UNIT_CHOICES,
                        help=f"the units the {what}'s numbers are in, overriding what the file says "
                             "(an OBJ folder without rig.json is read as cm otherwise)")


def add_batch_options(parser: argparse.ArgumentParser, items: str, prefix: str = "") -> None:
    """``--jobs``, ``--scheduler``, ``--resume``: how a batch of ``items`` runs (:func:`crossmap.batch.run_batch`)."""
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help=f"{prefix}worker processes of a local Dask cluster (default 1: in process)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help=f"{prefix}run on an existing Dask cluster (tcp://host:8786)")
    parser.add_argument("--resume", action="store_true", help=f"{prefix}skip {items} whose output exists")


def add_labels_option(p) -> None:
    p.add_argument("--labels", metavar="MAP.json",
                   help="label map: JSON object of capture label -> the rig's marker site, for labels the "
                        "rig's names do not match (case, '_', '-', '.', spaces and 'Subject:' prefixes "
                        "are matched without one)")


def add_writer_options(p, format_help: str = "") -> None:
    """``--format``, ``--time-unit``, ``--node``, ``--reduce``: which writer, and its options
    (``format_help``: what ``--format`` names besides the curves formats)."""
    from crossmap.io.anim import TIME_UNITS

    p.add_argument("--format", metavar="NAME",
                   help=f"output format by name, whatever the suffix says ({format_help}livelink (Live Link Face "
                        "CSV), curves-csv, npz, curves-json, anim, glb, gltf); t.livelink.csv is Live Link Face already")
    p.add_argument("--reduce", type=float, metavar="TOL", help="keyframe reduction tolerance (.anim .json .glb .gltf)")
    p.add_argument("--time-unit", choices=sorted(TIME_UNITS), metavar="UNIT",
                   help=".anim: Maya time unit of the keys (default: the one of the curves' rate, "
                        "film 24, pal 25, ntsc 30, show 48, palf 50, ntscf 60)")
    p.add_argument("--node", metavar="NAME", help=".anim: the blendShape node the curves drive (default blendShape1)")


def check_outputs(outputs, inputs, *, skip_existing: bool = False, prog: str = "crossmap") -> int:
    """Refuse to write any of ``outputs`` (paths, None for an output not asked for) over one of
    ``inputs`` (``(what, path)`` pairs: the command's own input files); say in one line how many
    existing files or folders will be replaced. Returns that number. ``skip_existing``: existing
    outputs are kept (``--resume``), so none is replaced."""
    from pathlib import Path

    read = {Path(p).resolve(): (what, p) for what, p in inputs if p is not None and str(p) != "-"}
    outputs = [Path(o) for o in outputs if o is not None and str(o) != "-"]
    for o in outputs:
        hit = read.get(o.resolve())
        if hit is not None:
            raise CrossmapError(f"{o}: is {hit[0]} this command reads; write the output elsewhere")
    existing = [o for o in outputs if o.exists()]
    if existing and not skip_existing:
        print(f"{prog}: replacing {existing[0]}" if len(existing) == 1 else
              f"{prog}: replacing {len(existing)} existing outputs ({existing[0]}, ...)", file=sys.stderr)
    return 0 if skip_existing else len(existing)


def add_capture_options(p) -> None:
    """How to read a capture: its units, up axis and labels, and the rig's units."""
    add_units_option(p, "capture")
    p.add_argument("--up", choices=("y", "z"), default="y", help=UP_HELP)
    p.add_argument("--rig-units", choices=UNIT_CHOICES, help="the rig's units, overriding what its files say")
    add_labels_option(p)


def add_solve_options(p) -> None:
    """The solve's neutral frame and regularization weights."""
    p.add_argument("--neutral-frame", type=int, metavar="N",
                   help="the frame showing the neutral (zero-weight) face; displacements are measured from it")
    p.add_argument("--l1", type=float, metavar="X", help="linear (L1) weight, relative to the basis' scale (default 0)")
    p.add_argument("--l2", type=float, metavar="X", help="ridge weight, relative to the basis' scale (default 0)")
    p.add_argument("--smooth", type=float, metavar="X",
                   help="second-difference weight of the whole-take solve, relative; 0 solves frame by frame "
                        "(default: chosen from the data by generalized cross-validation)")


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
            value = "  ".join(f"{k}={', '.join(map(str, v)) if isinstance(v, list) else v}" for k, v in value.items())
        print(f"  {key:18s} {value}")
