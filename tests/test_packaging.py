"""The distribution ships every package and the committed characters."""

import tomllib
from pathlib import Path

from crossmap.characters import CHARACTERS, committed_meshes
from crossmap.characters.ictface import ICT_NAME

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("crossmap", "dam")
             for p in (ROOT / top).rglob("__init__.py")}
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"


def test_committed_characters_are_package_data():
    folder = committed_meshes()
    assert sorted(p.name for p in folder.iterdir() if (p / "rig.json").is_file()) == sorted([*CHARACTERS, ICT_NAME])
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    shipped = {p.relative_to(folder).as_posix() for pattern in patterns["crossmap.meshes"] for p in folder.glob(pattern)}
    everything = {p.relative_to(folder).as_posix() for p in folder.glob("*/*") if p.is_file()}
    assert everything <= shipped, f"files in meshes/ no package-data pattern ships: {sorted(everything - shipped)}"


def test_reading_a_character_needs_no_libigl(monkeypatch):
    import subprocess
    import sys

    code = ("import sys; sys.modules['igl'] = None\n"
            "from crossmap.characters import load_character\n"
            "print(load_character('moss').n_controls)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "11"
