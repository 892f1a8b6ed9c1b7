"""`crossmap rig` and `crossmap capture` (crossmap/cli_assets.py): rig info and convert, capture
info; bad input first (exit 2, one line, nothing written)."""

import json
import subprocess
import sys

from crossmap.cli import main

from fixtures import MESHES


def _run(*args, **kw):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, **kw)


def test_capture_info_on_a_rig_says_so(capsys):
    assert main(["capture", "info", str(MESHES / "moss")]) == 2
    err = capsys.readouterr().err  # not "empty rig folder": it is no rig that was asked for
    assert "moss: a folder is not a capture or curves; expected a capture or curves file (.c3d" in err
    assert err.count("\n") == 1


def test_rig_convert_never_writes_over_its_input(tmp_path, capsys):
    glb = tmp_path / "moss.glb"
    assert main(["rig", "convert", str(MESHES / "moss"), str(glb)]) == 0
    before = glb.read_bytes()
    assert main(["rig", "convert", str(glb), str(glb)]) == 2
    assert "moss.glb: is the input rig this command reads" in capsys.readouterr().err
    assert glb.read_bytes() == before


def test_rig_info_text_and_json(capsys):
    assert main(["rig", "info", str(MESHES / "moss")]) == 0
    out = capsys.readouterr().out
    assert "n_verts            1261" in out and "jawOpen[0,1]" in out
    assert main(["rig", "info", str(MESHES / "moss"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_verts"] == 1261 and info["n_controls"] == 11 and info["n_sites"] == 40
    assert info["controls"][0] == {"name": "jawOpen", "range": [0.0, 1.0]}
    assert len(info["bounds"]["min"]) == 3


def test_rig_convert_to_a_file_and_to_stdout(tmp_path):
    import crossmap

    assert main(["rig", "convert", str(MESHES / "moss"), str(tmp_path / "moss.glb")]) == 0
    glb = crossmap.load(tmp_path / "moss.glb")
    assert glb.n_controls == 11 and len(glb.sites) == 40
    r = subprocess.run([sys.executable, "-m", "crossmap.cli", "rig", "convert", str(MESHES / "moss"), "-",
                        "--format", "npz"], capture_output=True)
    assert r.returncode == 0 and r.stdout[:2] == b"PK"  # an NPZ (zip) on stdout
    (tmp_path / "moss.npz").write_bytes(r.stdout)
    assert crossmap.load(tmp_path / "moss.npz").controls == glb.controls


def test_units_option_and_the_implausible_size_warning(tmp_path):
    import crossmap
    from crossmap.io.objdir import write_obj

    rig = crossmap.load(MESHES / "moss")
    folder = tmp_path / "blender"  # an export in metres, no rig.json: read as cm it is 100x too small
    folder.mkdir()
    for name, V in [("neutral", rig.V), ("jawOpen", rig.V + rig.B[0])]:
        with open(folder / f"{name}.obj", "w") as f:
            write_obj(f, V / 100.0, rig.F)
    r = _run("crossmap.cli", "rig", "info", str(folder), "--json")
    assert r.returncode == 0 and r.stderr.count("\n") == 1
    assert "crossmap: warning:" in r.stderr and "implausible for a face; are the units m?" in r.stderr
    r = _run("crossmap.cli", "rig", "info", str(folder), "--json", "--units", "m")
    assert r.returncode == 0 and r.stderr == ""
    assert json.loads(r.stdout)["units"] == "m"


def test_capture_info_up_axis(tmp_path, capsys):
    import numpy as np

    import crossmap

    X = np.zeros((3, 2, 3))
    X[:, 1, 2] = 100.0  # marker 1 sits 100 mm above marker 0 in a z-up volume
    crossmap.save(crossmap.Capture(X, ["chin", "brow"], 60), tmp_path / "z.c3d")
    up = crossmap.load(tmp_path / "z.c3d").to_y_up("z")
    np.testing.assert_allclose(up.points[0, 1], [0, 100, 0], atol=1e-9)
    assert main(["capture", "info", str(tmp_path / "z.c3d"), "--up", "z", "--units", "cm", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["units"] == "cm"
