"""``make demo``: the main job on the bundled default data.

Loads every character in ``meshes/`` and prints its rig summary.
"""

from __future__ import annotations

import sys
from pathlib import Path

from crossmap.cli import rig_info
from crossmap.io import load_rig

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    meshes = ROOT / "meshes"
    print(f"characters in {meshes}:")
    for folder in sorted(p for p in meshes.iterdir() if (p / "rig.json").is_file()):
        info = rig_info(load_rig(folder))
        print(f"  {folder.name:8s} {info['n_verts']:5d} vertices {info['n_faces']:6d} faces "
              f"{info['n_controls']:2d} controls {info['n_sites']:2d} marker sites")
    return 0


if __name__ == "__main__":
    sys.exit(main())
