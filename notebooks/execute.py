"""Execute every notebook here in place, keeping its outputs (``make notebooks``).

The notebooks are committed executed, so a reader sees the figures in any notebook viewer;
``tests/test_notebooks.py`` re-executes them so they never rot, and checks that the committed
copies carry outputs.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from crossmap.io.atomic import atomic_file

HERE = Path(__file__).resolve().parent


def execute(path: Path, workdir: Path) -> nbformat.NotebookNode:
    """Run ``path`` top to bottom in ``workdir``; an error in a cell raises."""
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(workdir)}}).execute()
    return nb


def main(paths: list[str]) -> int:
    for path in map(Path, paths or sorted(HERE.glob("*.ipynb"))):
        with tempfile.TemporaryDirectory() as workdir:
            nb = execute(path, Path(workdir))
        with atomic_file(path, "w") as f:
            nbformat.write(nb, f)
        print(f"executed {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
