import numpy as np
import pytest

from crossmap.errors import RigError
from crossmap.core.rig import Rig, Sites, mirror_vertices, triangulate

from fixtures import grid_rig


# -- bad input ------------------------------------------------------------------------------
def test_rejects_bad_shapes_and_values(rig):
    V, F, B = rig.V, rig.F, rig.B
    with pytest.raises(RigError, match=r"V must be \(n_verts, 3\)"):
        Rig(V[:, :2], F, B, rig.controls)
    with pytest.raises(RigError, match="F must be"):
        Rig(V, F[:, :2], B, rig.controls)
    with pytest.raises(RigError, match="outside"):
        Rig(V, F + len(V), B, rig.controls)
    with pytest.raises(RigError, match="B must be"):
        Rig(V, F, B[:, :-1], rig.controls)
    with pytest.raises(RigError, match="control names has 2 entries but the data has 3"):
        Rig(V, F, B, rig.controls[:2])
    with pytest.raises(RigError, match="duplicate control names: shape0"):
        Rig(V, F, B, ["shape0", "shape0", "x"])
    bad = V.copy()
    bad[3, 1] = np.nan
    with pytest.raises(RigError, match="V contains NaN"):
        Rig(bad, F, B, rig.controls)
    badB = B.copy()
    badB[0, 0, 0] = np.inf
    with pytest.raises(RigError, match="B contains NaN"):
        Rig(V, F, badB, rig.controls)
    with pytest.raises(RigError, match="ranges"):
        Rig(V, F, B, rig.controls, ranges=[[1, 0]] * 3)
    with pytest.raises(RigError, match="ranges must be a regular array of numbers"):   # a rig.json typo
        Rig(V, F, B, rig.controls, ranges=[[0.0, 1.0], [0.0, 1, 0], [0.0, 1.0]])
    with pytest.raises(RigError, match="units"):
        Rig(V, F, B, rig.controls, units="inch")


def test_rejects_bad_sites_and_regions(rig):
    args = rig.V, rig.F, rig.B, rig.controls
    with pytest.raises(RigError, match="sum to 1"):
        Rig(*args, sites=Sites(("a",), [0], [[0.5, 0.5, 0.5]]))
    with pytest.raises(RigError, match="site faces"):
        Rig(*args, sites=Sites(("a",), [len(rig.F)], [[1, 0, 0]]))
    with pytest.raises(RigError, match="region 'x'"):
        Rig(*args, regions={"x": [len(rig.V)]})
    with pytest.raises(RigError, match="region 'x' must be a regular array of numbers"):
        Rig(*args, regions={"x": [0, "one"]})
    with pytest.raises(RigError, match="paired"):
        Rig(*args, regions={"lips_upper": [0, 1], "lips_lower": [2]})
    with pytest.raises(RigError, match=r"w must be \(3,\)"):
        rig.evaluate(np.zeros(4))
    with pytest.raises(RigError, match="no control named 'nope'"):
        rig.index("nope")
    with pytest.raises(RigError, match="no region 'jaw'"):
        rig.region("jaw")


# -- evaluation -----------------------------------------------------------------------------
def test_evaluate_is_linear_on_random_weights(rig):
    rng = np.random.default_rng(1)
    w1, w2 = rng.uniform(size=(2, rig.n_controls))
    a, b = rng.normal(size=2)
    lhs = rig.evaluate(a * w1 + b * w2) - rig.V
    rhs = a * (rig.evaluate(w1) - rig.V) + b * (rig.evaluate(w2) - rig.V)
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)
    np.testing.assert_allclose(rig.evaluate(np.eye(rig.n_controls)[1]), rig.V + rig.B[1])


def test_evaluate_batch_out_buffer_and_stream_agree(rig):
    w = np.random.default_rng(2).uniform(size=(23, rig.n_controls))
    full = rig.evaluate(w)
    assert full.shape == (23, rig.n_verts, 3)
    np.testing.assert_allclose(full[7], rig.evaluate(w[7]))
    out = np.empty_like(full)
    assert rig.evaluate(w, out=out) is out
    with pytest.raises(RigError, match="out must have shape"):
        rig.evaluate(w, out=np.empty((22, rig.n_verts, 3)))
    seen = 0
    for frames, verts in rig.iter_evaluate(w, chunk=5):
        assert len(verts) <= 5
        np.testing.assert_allclose(verts, full[frames])
        seen += len(verts)
    assert seen == 23


def test_site_positions_match_the_evaluated_surface(rig, quad_rig):
    for r in (rig, quad_rig):
        w = np.random.default_rng(3).uniform(size=(4, r.n_controls))
        verts = r.evaluate(w)
        expect = np.einsum("sc,tscd->tsd", r.sites.bary, verts[:, r.F[r.sites.faces]])
        np.testing.assert_allclose(r.site_positions(w), expect, atol=1e-12)
        np.testing.assert_allclose(r.site_positions(), r.site_neutral())


def test_lip_aperture_is_mean_paired_distance(rig):
    w = np.random.default_rng(4).uniform(size=rig.n_controls)
    V = rig.evaluate(w)
    expect = np.linalg.norm(V[rig.region("lips_upper")] - V[rig.region("lips_lower")], axis=1).mean()
    assert rig.lip_aperture(w) == pytest.approx(expect)


def test_triangulate_fans_quads():
    F = np.array([[0, 1, 2, 3]])
    np.testing.assert_array_equal(triangulate(F), [[0, 1, 2], [0, 2, 3]])


def test_mirror_vertices_finds_mirrors_and_rejects_asymmetry():
    rig = grid_rig(nx=7)
    m = mirror_vertices(rig.V, rig.F)
    np.testing.assert_allclose(rig.V[m] * [-1, 1, 1], rig.V, atol=1e-12)
    bent = rig.V.copy()
    bent[0, 0] += 0.3
    with pytest.raises(RigError, match="not mirror-symmetric"):
        mirror_vertices(bent, rig.F)
