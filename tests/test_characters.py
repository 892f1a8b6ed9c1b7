"""Acceptance checks on every committed character in meshes/."""

import numpy as np
import pytest

import crossmap
from crossmap.characters import BASE_SHAPES, CHARACTERS, HEAD_RIGID_MARKERS, MARKER_SET, build_character
from crossmap.core.rig import mirror_vertices

from fixtures import CHARACTER_NAMES, MESHES, assert_picture


FLIP = np.array([-1.0, 1.0, 1.0])


def test_meshes_folder_has_every_character():
    assert CHARACTER_NAMES == sorted(CHARACTERS)
    for name in CHARACTER_NAMES:
        assert_picture(MESHES / name / "preview.png", min_share=0.2)


@pytest.fixture(scope="module", params=CHARACTER_NAMES)
def char(request):
    return crossmap.load(MESHES / request.param)


def test_scale_and_controls_span_the_papers_table(char):
    assert 1_200 <= char.n_verts <= 9_500
    assert 11 <= char.n_controls <= 16
    assert set(BASE_SHAPES) <= set(char.controls)
    assert np.isfinite(char.V).all() and np.isfinite(char.B).all()


def test_jaw_open_parts_the_lips(char):
    gain = char.lip_aperture(char.weights(jawOpen=1)) - char.lip_aperture(char.weights())
    assert char.lip_aperture(char.weights()) < 1e-9  # lips touch in the neutral
    assert gain >= 0.15 * char.mouth_width()


def test_mouth_close_brings_the_lips_together(char):
    opened = char.lip_aperture(char.weights(jawOpen=1))
    for j in (0.3, 1.0):
        assert char.lip_aperture(char.weights(jawOpen=j, mouthClose=j)) < 0.02 * opened


def test_left_right_pairs_mirror(char):
    m = mirror_vertices(char.V, char.F)
    for name in char.controls:
        if name.endswith("_L"):
            L, R = char.B[char.index(name)], char.B[char.index(name[:-1] + "R")]
            assert np.abs(R - L[m] * FLIP).max() <= 1e-6 * char.diagonal, name
            assert np.abs(L).max() > 0.1  # the shape does something


def test_left_means_plus_x(char):
    d = char.B[char.index("mouthSmile_L")]
    moving = np.linalg.norm(d, axis=1) > 0.5 * np.linalg.norm(d, axis=1).max()
    assert (char.V[moving, 0] > 0).all()


def test_marker_sites_and_rigid_head(char):
    labels = set(char.sites.labels)
    assert labels == set(MARKER_SET) | set(HEAD_RIGID_MARKERS)
    assert len(MARKER_SET) >= 30 and len(HEAD_RIGID_MARKERS) >= 4
    basis = char.site_basis()
    rigid = [char.sites.labels.index(k) for k in HEAD_RIGID_MARKERS]
    assert np.abs(basis[:, rigid]).max() == 0
    assert np.abs(char.B[:, char.region("head_rigid")]).max() == 0
    lips = [char.sites.labels.index(k) for k in ("ULip_C", "LLip_C")]
    jaw = char.index("jawOpen")
    assert basis[jaw, lips[1], 1] < -0.5 and abs(basis[jaw, lips[0], 1]) < 0.05


def test_evaluate_is_linear(char):
    rng = np.random.default_rng(0)
    w1, w2 = rng.uniform(size=(2, char.n_controls))
    lhs = char.evaluate(w1 + 2 * w2) - char.V
    np.testing.assert_allclose(lhs, (char.evaluate(w1) - char.V) + 2 * (char.evaluate(w2) - char.V), atol=1e-9)


def test_build_is_deterministic_and_matches_meshes():
    a, b = build_character("moss"), build_character("moss")
    np.testing.assert_array_equal(a.B, b.B)
    committed = crossmap.load(MESHES / "moss")
    np.testing.assert_allclose(a.V, committed.V, atol=1e-6)
    np.testing.assert_allclose(a.B, committed.B, atol=1e-6)
    np.testing.assert_array_equal(a.F, committed.F)
