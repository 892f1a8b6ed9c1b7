"""``make demo``: the main job on the bundled default data.

1. Loads every character in ``meshes/`` and prints its rig summary.
2. Generates the default virtual-actor corpus (100 takes, seed 0, character ``tilly``, actor
   ``actor``) into ``demo-out/corpus`` and prints what it wrote.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from crossmap.cli import run
from crossmap.describe import describe
from crossmap.io import load_rig

ROOT = Path(__file__).resolve().parents[1]


def _demo(args) -> None:
    meshes = ROOT / "meshes"
    print(f"characters in {meshes}:")
    for folder in sorted(p for p in meshes.iterdir() if (p / "rig.json").is_file()):
        info = describe(load_rig(folder))
        print(f"  {folder.name:8s} {info['n_verts']:5d} vertices {info['n_faces']:6d} faces "
              f"{info['n_controls']:2d} controls {info['n_sites']:2d} marker sites")
    from .cli import main as dam_main

    print(f"\nvirtual actor corpus -> {args.out}")
    code = dam_main(["corpus", "--out", str(args.out)] + (["--quiet"] if args.quiet else []))
    if code:
        raise SystemExit(code)


def run_demo(out, *, corpus=None, takes=100, progress=True) -> dict:
    """What ``dam demo`` runs (for now the characters and the corpus; the pipeline is arriving)."""
    from types import SimpleNamespace

    corpus = Path(out) / "corpus" if corpus is None else Path(corpus)
    _demo(SimpleNamespace(out=corpus, quiet=not progress))
    return {"page": str(corpus / "manifest.json")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dam.demo", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "demo-out" / "corpus")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    return run(_demo, args, "demo")


if __name__ == "__main__":
    sys.exit(main())
