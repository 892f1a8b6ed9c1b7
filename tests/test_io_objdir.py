import json
import shutil

import numpy as np
import pytest

import crossmap
from crossmap.errors import CrossmapError, FileAccessError, FormatError
from crossmap.io.objdir import read_obj

from fixtures import assert_rigs_equal, grid_rig, ICT


@pytest.fixture
def folder(tmp_path, rig):
    path = tmp_path / "rig"
    crossmap.save(rig, path)
    return path


# -- bad input ------------------------------------------------------------------------------
def test_empty_folder(tmp_path):
    with pytest.raises(FormatError, match="empty rig folder"):
        crossmap.load(tmp_path)


def test_missing_neutral(folder):
    (folder / "neutral.obj").unlink()
    with pytest.raises(FormatError, match="missing neutral.obj"):
        crossmap.load(folder)


def test_topology_mismatch_names_file_and_counts(folder):
    lines = (folder / "shape1.obj").read_text().splitlines()
    vlines = [i for i, line in enumerate(lines) if line.startswith("v ")]
    del lines[vlines[-1]]
    (folder / "shape1.obj").write_text("\n".join(lines))
    with pytest.raises(FormatError, match=r"shape1.obj: topology mismatch: 29 vertices, neutral.obj has 30"):
        crossmap.load(folder)


def test_face_mismatch(folder):
    text = (folder / "shape2.obj").read_text().replace("f 1 2 8", "f 1 8 2", 1)
    (folder / "shape2.obj").write_text(text)
    with pytest.raises(FormatError, match="shape2.obj: topology mismatch: faces differ"):
        crossmap.load(folder)


def test_nan_vertex(folder):
    text = (folder / "shape0.obj").read_text()
    first_v = next(line for line in text.splitlines() if line.startswith("v "))
    (folder / "shape0.obj").write_text(text.replace(first_v, "v nan 0 0", 1))
    with pytest.raises(FormatError, match="shape0.obj: vertex 0 is NaN or infinite"):
        crossmap.load(folder)


def test_duplicate_target_names(folder):
    shutil.copy(folder / "shape0.obj", folder / "Shape0.obj")
    (folder / "rig.json").unlink()
    with pytest.raises(FormatError, match="duplicate target names: Shape0, shape0"):
        crossmap.load(folder)


def test_truncated_and_binary_obj(folder, tmp_path):
    text = (folder / "neutral.obj").read_text()
    (folder / "neutral.obj").write_text(text[: len(text) // 2] + "\nv 1.0 2")
    with pytest.raises(FormatError, match="neutral.obj: malformed vertex record"):
        crossmap.load(folder)
    bad = tmp_path / "bin.obj"
    bad.write_bytes(b"\x89PNG\xff\xfe\x00")
    with pytest.raises(FormatError, match="not a text OBJ"):
        read_obj(bad)


def test_rig_json_errors(folder):
    (folder / "rig.json").write_text("{not json")
    with pytest.raises(FormatError, match="rig.json: invalid JSON"):
        crossmap.load(folder)
    (folder / "rig.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(FormatError, match="expected 'crossmap-rig'"):
        crossmap.load(folder)
    (folder / "rig.json").write_text(json.dumps({"controls": "jawOpen"}))
    with pytest.raises(FormatError, match="rig.json: controls must be a list"):
        crossmap.load(folder)
    (folder / "rig.json").write_text(json.dumps({"sites": {"a": {"face": 0}}}))
    with pytest.raises(FormatError, match="rig.json: sites must map labels"):
        crossmap.load(folder)
    (folder / "rig.json").write_text(json.dumps({"sites": {"a": {"face": 0, "bary": [1, 0]}}}))
    with pytest.raises(FormatError, match="site bary must be"):
        crossmap.load(folder)
    (folder / "rig.json").write_text(json.dumps({"controls": [{"name": "gone"}]}))
    with pytest.raises(FormatError, match="gone.obj: target 'gone' listed in rig.json is missing"):
        crossmap.load(folder)


def test_not_a_folder_and_unknown_suffix(tmp_path):
    f = tmp_path / "x.XYZ"
    f.write_text("1 2 3")
    with pytest.raises(FormatError, match=r"a \.XYZ file is no format crossmap reads; readable: .*\.c3d.* or a rig folder"):
        crossmap.load(f)
    f.write_text("")
    with pytest.raises(FormatError, match=r"x.XYZ: the file is empty \(0 bytes\)"):
        crossmap.load(f)
    with pytest.raises(FileAccessError, match="missing: no such file"):
        crossmap.load(tmp_path / "missing")


# -- round trips ----------------------------------------------------------------------------
@pytest.mark.parametrize("quads", [False, True])
def test_obj_folder_round_trip(tmp_path, quads):
    rig = grid_rig(quads=quads)
    crossmap.save(rig, tmp_path / "r")
    assert_rigs_equal(rig, crossmap.load(tmp_path / "r"), atol=1e-8)


def test_save_replaces_folder_atomically(tmp_path, rig):
    crossmap.save(rig, tmp_path / "r")
    crossmap.save(grid_rig(n_shapes=2), tmp_path / "r")
    assert crossmap.load(tmp_path / "r").n_controls == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_save_refuses_to_replace_unrelated_things(tmp_path, rig):
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("keep me")
    with pytest.raises(CrossmapError, match="not empty and has no rig.json; refusing"):
        crossmap.save(rig, tmp_path / "notes")
    (tmp_path / "file").write_text("keep me too")
    with pytest.raises(CrossmapError, match="not a folder; refusing"):
        crossmap.save(rig, tmp_path / "file")
    assert (tmp_path / "notes" / "todo.txt").read_text() == "keep me"
    assert (tmp_path / "file").read_text() == "keep me too"
    (tmp_path / "empty").mkdir()
    crossmap.save(rig, tmp_path / "empty")
    assert crossmap.load(tmp_path / "empty").n_controls == 3


def test_failed_save_keeps_the_old_folder(tmp_path, rig, monkeypatch):
    crossmap.save(rig, tmp_path / "r")
    import crossmap.io.objdir as objdir

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(objdir, "write_obj", boom)
    with pytest.raises(FileAccessError, match="r: cannot write: disk full"):
        crossmap.save(grid_rig(n_shapes=2), tmp_path / "r")
    assert crossmap.load(tmp_path / "r").n_controls == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


@pytest.mark.skipif(not ICT.is_dir(), reason="../shared/external/ict-facekit not present")
def test_ict_facekit_loads_as_shipped():
    rig = crossmap.load(ICT)
    assert rig.n_controls == 53 and rig.n_verts == 13294
    assert rig.F.shape == (13226, 4)
    assert "jawOpen" in rig.controls and "mouthSmile_L" in rig.controls
    manifest = json.loads((ICT / "manifest.json").read_text())
    assert sorted(manifest["targets"]) == sorted(rig.controls)
    k = rig.index("jawOpen")
    assert np.linalg.norm(rig.B[k], axis=1).max() == pytest.approx(manifest["max_displacement"]["jawOpen"], rel=1e-6)


@pytest.mark.skipif(not ICT.is_dir(), reason="../shared/external/ict-facekit not present")
def test_ict_facekit_gets_sites_and_standard_regions():
    rig = crossmap.load(ICT)
    manifest = json.loads((ICT / "manifest.json").read_text())
    assert len(rig.sites) == 68 + 6 and rig.sites.labels[48] == "lm48" and rig.sites.labels[-1] == "rigid5"
    np.testing.assert_allclose(rig.site_neutral()[:68], rig.V[manifest["landmarks_68"]], atol=1e-12)
    assert {"lips_upper", "lips_lower", "mouth_corners", "jaw", "head_rigid", "face", "mouth_socket"} <= set(rig.regions)
    # the rigid sites sit where no expression moves anything, on the skull
    assert np.abs(rig.site_basis()[:, 68:]).max() == 0
    assert (rig.site_neutral()[68:, 1] > rig.V[manifest["landmarks_68"][27], 1]).all()
    # the lip rows measure the mouth: closed at rest, open with the jaw
    rest = rig.lip_aperture(np.zeros(rig.n_controls))
    assert rest < 0.1 and rig.lip_aperture(rig.weights(jawOpen=1)) > 20 * rest
    assert 4.0 < rig.mouth_width() < 5.0
    left, right = rig.V[rig.region("mouth_corners")]
    assert left[0] > 0 > right[0]  # the character's left (+x) first, as our characters have it


@pytest.mark.skipif(not ICT.is_dir(), reason="../shared/external/ict-facekit not present")
def test_dam_corpus_on_the_ict_rig(tmp_path, capsys):
    from dam.cli import main as dam_main
    from dam.corpus import read_corpus

    assert dam_main(["corpus", "--out", str(tmp_path / "c"), "--takes", "2",
                     "--character", str(ICT), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("dam: warning: the actor has no key pose for character controls: browDown_L")
    corpus = read_corpus(tmp_path / "c", require=("capture", "curves", "alignment"))
    rig = crossmap.load(ICT)
    assert corpus.controls == rig.controls
    truth = corpus.takes["take000"].curves
    # one-sided ICT controls take the virtual actor's sideless drives
    np.testing.assert_array_equal(truth["mouthUpperUp_L"], truth["mouthUpperUp_R"])
    assert truth["mouthUpperUp_L"].max() > 0.05 and truth["eyeBlink_L"].max() == 0
    keys = corpus.keys
    assert "mouthUpperUp_L" in keys.controls and "eyeBlink_L" not in keys.controls
    keys.check(crossmap.load(tmp_path / "c" / "keys.c3d").n_frames, rig.controls)
