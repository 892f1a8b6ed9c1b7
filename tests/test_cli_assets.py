"""`crossmap rig` and `crossmap capture` (crossmap/cli_assets.py): rig info and convert, capture
info and convert; bad input first (exit 2, one line, nothing written), then every capture format
through `capture convert` and back, and curves files."""

import json
import subprocess
import sys

import numpy as np
import pytest

import crossmap
from crossmap import Capture, Curves
from crossmap.cli import main

from fixtures import MESHES, face_capture, of_capture, read_anim


def _run(*args, **kw):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, **kw)


def cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def markers(n=20, m=5, seed=0, units="mm") -> Capture:
    """Marker tracks with gaps (marker 1 in frames 5-11, the last marker in the last 3 frames), in
    float32 numbers so that C3D holds them exactly."""
    rng = np.random.default_rng(seed)
    X = (rng.normal(size=(n, m, 3)) * 100).astype(np.float32).astype(np.float64)
    X[5:12, 1] = np.nan
    X[-3:, m - 1] = np.nan
    return Capture(X, ["ULip_C", "LLip_C", "Corner_L", "Corner_R", "Sub:Nose"][:m], 120.0, units)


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


def test_capture_convert_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys):
    take = tmp_path / "take.c3d"
    crossmap.save(markers(), take)
    curves = tmp_path / "c.csv"
    crossmap.save(Curves(np.zeros((3, 1)), ["jawOpen"], 30.0), curves)
    (tmp_path / "empty.trc").write_bytes(b"")
    (tmp_path / "folder").mkdir()
    cases = [([take, tmp_path / "t.xyz"], "t.xyz: cannot write a capture as '.xyz'; writable: .c3d (c3d), "
                                          ".csv (openface), .json (mediapipe-json), .npz (npz, mediapipe-npz), .trc (trc)"),
             ([take, tmp_path / "t.npz", "--format", "teapot"], "t.npz: no format 'teapot' writes a capture"),
             ([take, tmp_path / "t.npz", "--format", "anim"], "no format 'anim' writes a capture"),
             ([take, take], "take.c3d: is the input file this command reads"),
             ([take, tmp_path / "folder"], "folder: is a folder; give the file to write"),
             ([tmp_path / "empty.trc", tmp_path / "t.c3d"], "empty.trc: the file is empty (0 bytes)"),
             ([take, tmp_path / "t.trc", "--format", "c3d"], "t.trc: a .trc file is trc, not the c3d format"),
             ([take, "-"], "-: writing a capture to a stream needs a format name"),
             ([take, tmp_path / "t.trc", "--reduce", "0.1"], "--reduce applies to curves files, not a capture"),
             ([curves, tmp_path / "c.anim", "--up", "z"], "c.csv: --up applies to marker captures, not curves"),
             ([curves, tmp_path / "c.trc"], "c.trc: cannot write curves as '.trc'; writable: .anim (anim)"),
             ([curves, tmp_path / "c.glb"], "c.glb: writing .glb needs the rig"),
             ([curves, tmp_path / "c.anim", "--rig", MESHES / "moss"], "c.anim: --rig applies to curves written as "
                                                                        ".glb or .gltf, not the anim format"),
             ([take, tmp_path / "t.trc", "--node", "bs", "--rig", MESHES / "moss"], "--node, --rig apply to curves"),
             ([MESHES / "moss", tmp_path / "m.c3d"], "moss: a folder is not a capture or curves"),
             # a capture a format cannot hold: the writer's own words, naming the output
             ([take, tmp_path / "of.csv"], "of.csv: an OpenFace file holds landmarks of0 ... of67 in order; "
                                           "the capture has 5 markers"),
             ([take, tmp_path / "mp.npz", "--format", "mediapipe-npz"],
              "mp.npz: a MediaPipe file holds landmarks mp0 ... mp467 (or mp477) in order")]
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv, message in cases:
        code, out, err = cli(capsys, "capture", "convert", *argv)
        assert code == 2 and err.count("\n") == 1 and err.startswith("crossmap: error: ") and message in err, \
            (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before and crossmap.load(take).n_frames == 20


def test_convert_puts_no_binary_file_on_a_terminal(tmp_path, capsys, monkeypatch):
    take = tmp_path / "take.c3d"
    crossmap.save(markers(), take)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    code, out, err = cli(capsys, "capture", "convert", take, "-", "--format", "c3d")
    assert code == 2 and out == "" and "-: the c3d format is binary; redirect stdout" in err
    code, out, err = cli(capsys, "rig", "convert", MESHES / "moss", "-", "--format", "npz")
    assert code == 2 and out == "" and "-: the npz format is binary" in err
    code, _, err = cli(capsys, "rig", "convert", MESHES / "moss", tmp_path / "moss.xyz")
    assert code == 2 and "moss.xyz: cannot write a rig as '.xyz'; writable: a folder (obj-folder), .glb (glb)" in err
    code, out, _ = cli(capsys, "capture", "convert", take, "-", "--format", "trc")  # text is fine
    assert code == 0 and out.startswith("PathFileType")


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


def test_capture_info_says_what_is_wrong_and_rounds(short_take, tmp_path, capsys):
    (tmp_path / "empty.c3d").write_bytes(b"")
    cases = [(["capture", "info", tmp_path / "empty.c3d"], "empty.c3d: the file is empty"),
             (["capture", "info", MESHES / "tilly"], "a folder is not a capture or curves")]
    for argv, message in cases:
        code, _, err = cli(capsys, *argv)
        assert code == 2 and err.count("\n") == 1 and message in err, (argv, err)
    code, out, _ = cli(capsys, "capture", "info", short_take)
    assert code == 0 and "  duration_s         1.0\n" in out
    assert "gaps" in out and "bounds" in out
    info = json.loads(cli(capsys, "capture", "info", short_take, "--json")[1])
    assert info["markers"][0].keys() >= {"label", "missing_frames", "gaps", "longest_gap"}
    assert len(info["bounds"]["min"]) == 3


# -- capture convert: every format the registry writes captures in, read back ------------------
@pytest.mark.parametrize("suffix, fmt", [(".c3d", None), (".trc", None), (".npz", None), (".npz", "npz")])
def test_marker_formats_round_trip_exactly_with_their_gaps(tmp_path, capsys, suffix, fmt):
    cap = markers()
    src = tmp_path / "in.trc" if suffix != ".trc" else tmp_path / "in.c3d"
    crossmap.save(cap, src)
    out = tmp_path / f"out{suffix}"
    code, _, err = cli(capsys, "capture", "convert", src, out, *(["--format", fmt] if fmt else []))
    assert code == 0 and err == f"wrote {out}\n"
    back = crossmap.load(out)
    assert back.labels == cap.labels and back.fps == cap.fps and back.units == cap.units
    np.testing.assert_array_equal(back.points, cap.points)  # NaN gaps compare equal


@pytest.mark.parametrize("suffix, fmt", [(".npz", "mediapipe-npz"), (".json", None)])
def test_mediapipe_round_trip_keeps_the_lost_frame(tmp_path, capsys, suffix, fmt):
    cap = face_capture(468)
    src = tmp_path / "landmarks.npz"
    crossmap.save(cap, src)  # crossmap's own NPZ: any capture
    out = tmp_path / f"clip{suffix}"
    assert cli(capsys, "capture", "convert", src, out, *(["--format", fmt] if fmt else []))[0] == 0
    back = crossmap.load(out)  # recognized by content as MediaPipe's
    assert back.labels == cap.labels and back.fps == cap.fps and back.units == "cm"
    assert np.isnan(back.points[3]).all() and np.isfinite(np.delete(back.points, 3, axis=0)).all()
    np.testing.assert_allclose(back.points, cap.points, atol=1e-9)
    # and the other way: 468 landmarks into a marker format
    c3d = tmp_path / "clip.c3d"
    assert cli(capsys, "capture", "convert", out, c3d)[0] == 0
    np.testing.assert_allclose(crossmap.load(c3d).points, cap.points, atol=1e-5)  # C3D's float32
    assert crossmap.load(c3d).labels == cap.labels


def test_openface_round_trip_keeps_the_lost_frame(tmp_path, capsys):
    cap = of_capture()
    src = tmp_path / "of.trc"
    crossmap.save(cap, src)
    out = tmp_path / "of.csv"
    assert cli(capsys, "capture", "convert", src, out)[0] == 0
    back = crossmap.load(out)
    assert back.labels == cap.labels and back.fps == cap.fps
    np.testing.assert_allclose(back.points, cap.points, atol=1e-12)  # NaN in the same places
    assert out.read_text().splitlines()[3].split(", ")[4] == "0"      # written as OpenFace writes a lost face


def test_stdout_up_axis_and_units(tmp_path, capsys):
    cap = markers()
    src = tmp_path / "z_up.c3d"
    crossmap.save(cap, src)
    code, out, err = cli(capsys, "capture", "convert", src, "-", "--format", "trc", "--up", "z", "--units", "cm")
    assert code == 0 and err == ""
    (tmp_path / "back.trc").write_text(out)
    back = crossmap.load(tmp_path / "back.trc")
    assert back.units == "cm" and back.labels == cap.labels
    np.testing.assert_array_equal(back.points, cap.to_y_up("z").points)  # the same numbers, y-up, said to be cm
    assert cli(capsys, "capture", "convert", src, tmp_path / "back.trc")[2] == \
        f"crossmap: replacing {tmp_path / 'back.trc'}\nwrote {tmp_path / 'back.trc'}\n"


def test_curves_files_convert_too(tmp_path, capsys):
    rng = np.random.default_rng(1)
    cv = Curves(rng.uniform(0, 1, size=(30, 2)), ["jawOpen", "mouthClose"], 30.0)
    src = tmp_path / "c.csv"
    crossmap.save(cv, src)
    for name, flags in [("c.livelink.csv", []), ("c.npz", []), ("c.json", []), ("c.anim", ["--node", "face_bs"]),
                        ("c.glb", ["--rig", MESHES / "moss"])]:
        code, _, err = cli(capsys, "capture", "convert", src, tmp_path / name, *flags)
        assert code == 0 and err == f"wrote {tmp_path / name}\n", (name, err)
    for name in ("c.npz", "c.json"):
        back = crossmap.load(tmp_path / name)
        assert back.controls == cv.controls and back.fps == 30.0
        np.testing.assert_allclose(back.values, cv.values, atol=1e-12)
    back = crossmap.load(tmp_path / "c.livelink.csv", fps=30.0, names=cv.controls)
    np.testing.assert_allclose(back.values, cv.values, atol=1e-6)
    doc = read_anim((tmp_path / "c.anim").read_text())
    assert doc["header"]["timeUnit"] == "ntsc" and "face_bs" in (tmp_path / "c.anim").read_text()
