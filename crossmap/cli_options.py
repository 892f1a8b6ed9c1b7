"""Command-line options and checks the ``crossmap`` and ``dam`` commands share: the label map,
the writer options (``--format``, ``--reduce``, ``--time-unit``, ``--node``), and the rule that no
command writes over one of its own inputs."""

from __future__ import annotations

import sys

from crossmap.errors import CrossmapError

__all__ = ["add_labels_option", "add_writer_options", "check_outputs"]


def add_labels_option(p) -> None:
    p.add_argument("--labels", metavar="MAP.json",
                   help="label map: JSON object of capture label -> the rig's marker site, for labels the "
                        "rig's names do not match (case, '_', '-', '.', spaces and 'Subject:' prefixes "
                        "are matched without one)")


def add_writer_options(p) -> None:
    """``--format``, ``--time-unit``, ``--node``, ``--reduce``: which writer, and its options."""
    from crossmap.io.anim import TIME_UNITS

    p.add_argument("--format", metavar="NAME",
                   help="output format by name, whatever the suffix says (livelink: Live Link Face CSV; "
                        "csv, npz, json, anim, glb, gltf); t.livelink.csv is Live Link Face already")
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
