"""meshes/ict, ICT-FaceKit's face as a character: loadable without the shared data, the 40 sites where
the virtual actor's markers correspond, its regions, a corpus made on it and a capture retargeted
onto it; rebuilt from the shared copy, it is what is committed."""

import json
import warnings

import numpy as np
import pytest

import crossmap
from crossmap.characters import HEAD_RIGID_MARKERS, MARKER_SET, load_character
from crossmap.characters.ictface import ICT_NAME, RIGID_TOLERANCE_MM, SPEECH_PREFIXES, build_ict, ict_character
from crossmap.core.rig import head_rigid_sites
from crossmap.errors import CrossmapError

from fixtures import MESHES

FOLDER = MESHES / ICT_NAME


@pytest.fixture(scope="module")
def face():
    return load_character(ICT_NAME)


# -- bad input ------------------------------------------------------------------------------
def test_a_folder_that_is_not_ict_facekit_is_refused(tmp_path):
    with pytest.raises(CrossmapError, match="not an ICT-FaceKit folder .no manifest.json."):
        build_ict(tmp_path)
    moss = load_character("moss")
    bare = crossmap.Rig(moss.V, moss.F, moss.B, moss.controls)
    with pytest.raises(CrossmapError, match="lacks the regions lips_upper, lips_lower, mouth_socket"):
        ict_character(bare, np.arange(68))


# -- the committed character ----------------------------------------------------------------
def test_committed_with_its_licence_and_attribution_and_small():
    names = sorted(p.name for p in FOLDER.iterdir())
    assert names == ["LICENSE", "README.md", "deltas.npz", "neutral.obj", "preview.png", "rig.json"]
    assert "MIT License" in (FOLDER / "LICENSE").read_text() and "USC Institute for Creative Technologies" in \
        (FOLDER / "LICENSE").read_text()
    assert "ICT-FaceKit" in (FOLDER / "README.md").read_text()
    assert sum(p.stat().st_size for p in FOLDER.iterdir()) < 5e6   # the repository may grow by 15 MB


def test_controls_are_the_speech_expressions(face):
    assert face.n_verts == 13294 and face.F.shape == (13226, 4) and face.units == "cm"
    assert face.n_controls == 29 and all(n.startswith(SPEECH_PREFIXES) for n in face.controls)
    assert {"jawOpen", "mouthClose", "mouthPucker", "mouthFunnel", "mouthSmile_L", "mouthPress_R"} <= set(face.controls)


def test_the_forty_sites_with_the_labels_every_character_carries(face):
    assert face.sites.labels == tuple(MARKER_SET) + tuple(HEAD_RIGID_MARKERS)
    P = face.site_positions()
    left = [k for k, label in enumerate(face.sites.labels) if label.endswith(("_L", "_L1", "_L2", "_L3"))]
    for k in left:   # the face is symmetric: every left site mirrors its right one
        mirror = face.sites.labels.index(face.sites.labels[k].replace("_L", "_R"))
        assert P[k, 0] > 0.5 and np.abs(P[k] * [-1, 1, 1] - P[mirror]).max() < 0.02, face.sites.labels[k]
    y = dict(zip(face.sites.labels, P[:, 1]))
    # top to bottom down the midline, as on the virtual actor
    order = ["Forehead_C", "NoseBridge", "UOut_C", "ULip_C", "LLip_C", "LOut_C", "Chin_C", "ChinLow_C"]
    assert all(y[a] > y[b] for a, b in zip(order, order[1:])), {k: round(y[k], 2) for k in order}


def test_lip_sites_ride_their_own_lip_and_the_corners_the_corners(face):
    basis = face.site_basis()
    jaw = face.index("jawOpen")
    for side in ("C", "L1", "R1", "L2", "R2"):
        upper, lower = (face.sites.labels.index(f"{lip}_{side}") for lip in ("ULip", "LLip"))
        assert basis[jaw, lower, 1] < -0.8 and abs(basis[jaw, upper, 1]) < 0.3 * abs(basis[jaw, lower, 1]), side
    corners = face.V[face.region("mouth_corners")]
    P = face.site_positions()
    for label, corner in zip(("Corner_L", "Corner_R"), corners):
        assert np.linalg.norm(P[face.sites.labels.index(label)] - corner) < 0.4


def test_head_rigid_sites_are_rigid_and_found_as_such(face):
    rigid = [face.sites.labels.index(k) for k in HEAD_RIGID_MARKERS]
    assert sorted(head_rigid_sites(face)) == rigid
    moved_mm = np.linalg.norm(face.site_basis()[:, rigid], axis=2) * 10
    assert moved_mm.max() <= RIGID_TOLERANCE_MM
    region_mm = np.linalg.norm(face.B[:, face.region("head_rigid")], axis=2).max() * 10
    assert region_mm <= RIGID_TOLERANCE_MM * (1 + 2 ** -10)   # float16 rounding of the deltas


def test_regions_and_the_mouth(face):
    assert {"lips_upper", "lips_lower", "mouth_corners", "jaw", "head_rigid", "mouth_socket", "face"} <= set(face.regions)
    closed = face.lip_aperture(face.weights())
    opened = face.lip_aperture(face.weights(jawOpen=1.0))
    assert opened - closed > 0.3 * face.mouth_width()
    assert face.lip_aperture(face.weights(jawOpen=0.5, mouthClose=0.5)) < closed + 0.2 * (opened - closed)


def test_the_stylized_characters_curves_play_on_the_face(face):
    from crossmap import Curves
    from crossmap.errors import CurvesError
    from crossmap.io.arkit import transfer

    tilly = load_character("tilly")
    curves = Curves(np.random.default_rng(0).random((7, tilly.n_controls)), tilly.controls, 30.0, start=0.5)
    spoken = transfer(curves, face.controls)
    assert set(spoken.controls) <= set(face.controls) and spoken.start == 0.5 and len(spoken.controls) == 20
    for name in ("jawOpen", "mouthPucker", "cheekPuff_L", "mouthUpperUp_R", "mouthPress_L"):
        source = name if name in tilly.controls else name[:-2]   # one-sided controls take the sideless curve
        np.testing.assert_array_equal(spoken[name], curves[source])
    back = transfer(spoken, tilly.controls)   # and back: a sideless control is the mean of both sides
    np.testing.assert_allclose(back["mouthUpperUp"], curves["mouthUpperUp"])
    with pytest.raises(CurvesError, match="none of the curves .browUp. drives a control"):
        transfer(Curves(np.zeros((3, 1)), ["browUp"], 30.0), face.controls)


def test_rig_info_prints_the_sites_and_regions(capsys):
    from crossmap.cli import main

    assert main(["rig", "info", str(FOLDER), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_sites"] == 40 and info["sites"] == list(MARKER_SET) + list(HEAD_RIGID_MARKERS)
    assert {"lips_upper", "lips_lower", "mouth_corners", "head_rigid"} <= set(info["regions"])


def test_a_corpus_on_the_face_and_its_capture_retargeted_onto_it(tmp_path):
    """``dam corpus --character ict``, then a take's capture of the virtual actor by the geometric route:
    its markers correspond on the face by label, and the jaw and the rounding come back."""
    from crossmap.mapper import CrossMapper
    from dam.cli import main
    from dam.corpus import read_corpus

    assert main(["corpus", "--out", str(tmp_path / "c"), "--takes", "2", "--character", ICT_NAME, "--quiet"]) == 0
    corpus = read_corpus(tmp_path / "c")
    assert corpus.manifest["character"] == ICT_NAME and corpus.manifest["controls"] == list(load_character("ict").controls)
    take = corpus.split("train")[0]
    face = load_character(ICT_NAME)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # controls the markers cannot see stay at 0
        result = CrossMapper(rig=face).fit(take.capture).retarget(take.capture)
    assert result.space == "character" and len(result.labels) == 40
    for name in ("jawOpen", "mouthPucker"):
        r = np.corrcoef(result.curves[name], take.curves[name])[0, 1]
        assert r > 0.9, (name, r)


# -- rebuilt from the shared copy -----------------------------------------------------------
def test_crossmap_characters_ict_rebuilds_what_is_committed(tmp_path, capsys):
    from crossmap.cli import main

    from fixtures import ICT

    if not (ICT / "manifest.json").is_file():
        pytest.skip(f"ICT-FaceKit not found at {ICT}")
    assert main(["characters", "--out", str(tmp_path), "--ict", str(ICT), "--no-preview"]) == 0
    assert "ict: 13294 vertices, 13226 faces, 29 controls" in capsys.readouterr().out
    built = tmp_path / ICT_NAME
    assert sorted(p.name for p in built.iterdir()) == ["LICENSE", "README.md", "deltas.npz", "neutral.obj", "rig.json"]
    for name in ("LICENSE", "README.md", "neutral.obj", "rig.json"):   # deterministic, to the byte
        assert (built / name).read_bytes() == (FOLDER / name).read_bytes(), name
    with np.load(built / "deltas.npz") as new, np.load(FOLDER / "deltas.npz") as old:
        assert new.files == old.files and all(np.array_equal(new[k], old[k]) for k in new.files)
