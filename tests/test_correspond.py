import warnings

import igl
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from crossmap import Capture
from crossmap.characters import HEAD_RIGID_MARKERS, MARKER_SET, load_character
from crossmap.errors import CorrespondenceWarning
from crossmap.markers.embedding import Embedding, embedding_basis
from crossmap.maths.rigid import Similarity, similarity_transform
from crossmap.markers.size import check_size as check_units
from crossmap.markers.closest import closest_point
from crossmap.markers.correspond import correspond
from crossmap.markers.labels import match_labels
from crossmap.markers.vertices import match_vertices
from crossmap.markers.transfer import region_scales, transfer_displacements
from crossmap.errors import CaptureError, RigError
from crossmap.core.rig import Rig, triangulate
from crossmap.markers.correspond import head_rigid_markers
from crossmap.headframe.stabilize import stabilize

from fixtures import grid_rig


@pytest.fixture(scope="module")
def characters():
    return {name: load_character(name) for name in ("tilly", "actor")}


def moved(X, R, s=1.0, t=(0.0, 0.0, 0.0)):
    return s * np.asarray(X) @ R.T + np.asarray(t)


def capture_of(points, labels, units="mm"):
    return Capture(np.asarray(points)[None], labels, 60.0, units)


# -- bad input ------------------------------------------------------------------------------
def test_match_labels_errors_and_warnings(characters):
    actor = characters["actor"]
    with pytest.raises(CaptureError, match="duplicate capture labels: ULip_C"):
        match_labels(["ULip_C", "LLip_C", "ULip_C"], actor)
    with pytest.raises(CaptureError, match=r"no capture label matches .*capture labels 'a', 'b', 'c', 'd', "
                                           r"'e', \.\.\. \(7 in all\); rig sites 'ULip_C', .*\(40 in all\)"):
        match_labels(list("abcdefg"), actor)
    with pytest.raises(CaptureError, match="'Actor:ULip_C' and 'ULip_C' both name rig site 'ULip_C'"):
        match_labels(["Actor:ULip_C", "ULip_C"], actor)
    with pytest.warns(CorrespondenceWarning, match="without a rig site are ignored: 'Hat_1'"):
        emb = match_labels(["Hat_1", "Actor:ULip_C", "LLip_C"], actor)
    assert emb.labels == ("Actor:ULip_C", "LLip_C") and list(emb.markers) == [1, 2]
    with pytest.raises(CaptureError, match=r"without a rig site \(strict\): 'Hat_1'"):
        match_labels(["Hat_1", "LLip_C"], actor, strict=True)
    bare = grid_rig()
    with pytest.raises(CaptureError, match="the rig has no marker sites"):
        match_labels(["a"], Rig(bare.V, bare.F, bare.B, bare.controls))


def test_match_vertices_errors_and_warnings():
    rig = grid_rig()
    with pytest.raises(CaptureError, match=r"label 'v30' names vertex 30 but the rig has 30 vertices \(v0 \.\. v29\)"):
        match_vertices(["v0", "v30"], rig)
    with pytest.raises(CaptureError, match="'v7' and 'v007' both name vertex 7"):
        match_vertices(["v7", "v007"], rig)
    with pytest.raises(CaptureError, match="no capture label is a vertex label"):
        match_vertices(["ULip_C"], rig)
    with pytest.warns(CorrespondenceWarning, match="not 'v<index>' are ignored: 'Hat'"):
        assert len(match_vertices(["v1", "Hat", "v2"], rig)) == 2
    with pytest.raises(CaptureError, match="strict"):
        match_vertices(["v1", "Hat"], rig, strict=True)
    loose = Rig(np.vstack([rig.V, [[5.0, 5.0, 5.0]]]), rig.F, np.pad(rig.B, ((0, 0), (0, 1), (0, 0))), rig.controls)
    with pytest.raises(CaptureError, match="label 'v030': vertex 30 is on no face"):
        match_vertices(["v1", "v030"], loose)


def test_correspond_rejects_bad_arguments(characters):
    actor = characters["actor"]
    cap = capture_of(actor.site_neutral() * 10, actor.sites.labels)
    with pytest.raises(CaptureError, match="method must be one of auto, labels, vertices, closest"):
        correspond(cap, actor, method="nearest")
    with pytest.raises(CaptureError, match=r"neutral frame must be an integer in \[0, 1\), got 3"):
        correspond(cap, actor, neutral=3)
    with pytest.raises(CaptureError, match=r"neutral positions must be \(40, 3\)"):
        correspond(cap, actor, neutral=np.zeros((39, 3)))
    gappy = cap.points[0].copy()
    gappy[2:] = np.nan
    with pytest.raises(CaptureError, match="usable corresponding points; the size check needs 2"):
        correspond(cap, actor, neutral=np.where(np.arange(40)[:, None] < 1, gappy, np.nan))
    with pytest.raises(CaptureError, match="shows 2 of the 40 matched markers; a similarity to the rig needs 3"):
        correspond(cap, actor, neutral=gappy)
    with pytest.raises(RigError, match="made for another rig"):
        correspond(cap, actor).basis(grid_rig())


def test_closest_point_rejects_bad_arguments(characters):
    tilly = characters["tilly"]
    P = tilly.V[:10]
    with pytest.raises(CaptureError, match=r"points must be \(n, 3\) with n >= 3"):
        closest_point(P[:2], tilly)
    with pytest.raises(CaptureError, match="must be finite"):
        closest_point(np.vstack([P, [np.nan] * 3]), tilly)
    with pytest.raises(CaptureError, match=r"trim must be in \[0, 0.5\)"):
        closest_point(P, tilly, trim=0.5)
    with pytest.raises(CaptureError, match="anchors must pair indices"):
        closest_point(P, tilly, anchors=([0, 1, 2], P[:2]))
    with pytest.raises(RigError, match="no whole face"):
        closest_point(P, tilly, region=[0, 1])
    line = np.outer(np.arange(4.0), [1.0, 2.0, 3.0])
    with pytest.raises(CaptureError, match="similarity needs 3 non-collinear"):
        similarity_transform(line, line)


@pytest.mark.parametrize("factor, units, words", [
    (10.0, "mm", "10x too large"), (1000.0, "mm", "1,000x too large"),
    (1.0, "cm", r"10x too large for the header's units \('cm'\); its points look like 'mm'"),
    (1.0, "m", r"1,000x too large for the header's units \('m'\); its points look like 'mm'"),
    (0.001, "mm", "1,000x too small"),
])
def test_unit_check_names_both_sizes(characters, factor, units, words):
    actor = characters["actor"]
    points = actor.site_neutral() * 10 * factor  # millimetre numbers, scaled
    with pytest.raises(CaptureError, match=rf"neutral spreads [\d.e+]+ {units}.* rig points it corresponds to "
                                           rf"spread 5.3\d+ cm: {words}"):
        correspond(capture_of(points, actor.sites.labels, units), actor)


def test_unit_check_on_the_dense_and_closest_point_routes(characters, ict):
    rig, lower, _ = ict
    labels = [f"v{i}" for i in lower]
    with pytest.raises(CaptureError, match="1,000x too large"):
        correspond(capture_of(rig.V[lower] * 10 * 1000, labels, "mm"), rig)
    correspond(capture_of(rig.V[lower] * 10, labels, "mm"), rig)  # the right units pass
    tilly = characters["tilly"]
    points = igl.random_points_on_mesh(400, tilly.V, triangulate(tilly.F), 0)[2] * 10  # mm
    with pytest.raises(CaptureError, match=r"10x too large for the header's units \('cm'\); its points look like 'mm'"):
        correspond(capture_of(points, [f"p{i}" for i in range(400)], "cm"), tilly, method="closest")
    assert check_units(points / 10, points / 10 * 1.5, "cm", "cm") == pytest.approx(1 / 1.5)


# -- transforms -----------------------------------------------------------------------------
def test_similarity_round_trip_and_transfer():
    rng = np.random.default_rng(0)
    R = Rotation.random(random_state=1).as_matrix()
    sim = Similarity(2.5, R, np.array([1.0, -2.0, 3.0]))
    X = rng.normal(size=(9, 3))
    np.testing.assert_allclose(sim.inverse().apply(sim.apply(X)), X, atol=1e-12)
    est = similarity_transform(X, sim.apply(X))
    assert est.s == pytest.approx(2.5) and np.allclose(est.R, R) and np.allclose(est.t, sim.t)
    D = rng.normal(size=(4, 9, 3))
    np.testing.assert_allclose(transfer_displacements(D, sim), sim.apply(X + D) - sim.apply(X), atol=1e-12)
    np.testing.assert_allclose(transfer_displacements(D, sim), sim.apply_vectors(D))


def test_region_scales_recover_a_wider_mouth():
    rng = np.random.default_rng(2)
    P = rng.normal(size=(12, 3))
    R = Rotation.random(random_state=3).as_matrix()
    mouth = np.arange(6)
    Q = 1.5 * P @ R.T + 4.0
    centre = Q[mouth].mean(axis=0)
    Q[mouth] = centre + 1.2 * (Q[mouth] - centre)  # the character's mouth is 20% wider still
    sim = Similarity(1.5, R, np.zeros(3))
    scales = region_scales(P, Q, sim, {"mouth": mouth})
    np.testing.assert_allclose(scales[mouth], 1.8)
    np.testing.assert_allclose(scales[6:], 1.5)
    D = rng.normal(size=(3, 12, 3))
    np.testing.assert_allclose(transfer_displacements(D, sim, scales)[:, mouth], 1.8 * D[:, mouth] @ R.T)
    with pytest.raises(CaptureError, match="region 'chin' has 1 finite points"):
        region_scales(P, Q, sim, {"chin": [0]})
    with pytest.raises(CaptureError, match=r"scales must be \(12,\)"):
        transfer_displacements(D, sim, scales[:5])


# -- (a) labels -----------------------------------------------------------------------------
def test_labels_on_the_actor_capture(characters):
    from dam.actor.takes import generate_takes

    tilly, actor = characters["tilly"], characters["actor"]
    take, _ = next(generate_takes(1, 0, tilly, actor))
    emb = correspond(take.capture, actor)
    assert emb.method == "labels" and emb.labels == actor.sites.labels
    np.testing.assert_array_equal(emb.faces, actor.sites.faces)
    A = emb.basis(actor)
    assert A.shape == (3 * 40, actor.n_controls)
    np.testing.assert_allclose(A.reshape(40, 3, -1).transpose(2, 0, 1), actor.site_basis())  # marker-major
    np.testing.assert_allclose(emb.neutral(actor), actor.site_neutral())
    # the similarity takes mm to cm and undoes the neutral frame's head pose (frame 0, the rest
    # posture of the opening silence, within 0.032 of zero weights)
    assert emb.unit_factor == 0.1 and emb.similarity.s == pytest.approx(0.1, rel=5e-3)
    frame = int(np.argmax(take.capture.visible.sum(axis=1)))
    truth = actor.site_positions(take.actor.values[frame])
    mapped = emb.similarity.apply(take.capture.points[frame])
    assert np.nanmax(np.linalg.norm(mapped - truth, axis=1)) < 0.1  # cm: 0.2 mm noise, 40 markers
    assert np.nanmax(emb.residual) < 0.1
    rigid = head_rigid_markers(emb, actor)
    assert [emb.labels[i] for i in rigid] == list(HEAD_RIGID_MARKERS)
    # actor -> character: the same labels on tilly; the similarity now includes the face change
    X_st, _, _ = stabilize(take.capture.points, frame, rigid)
    to_tilly = correspond(take.capture, tilly, neutral=X_st[frame])
    assert to_tilly.labels == tilly.sites.labels
    Q = tilly.site_neutral()
    assert to_tilly.similarity.s == pytest.approx(0.1 * _spread(Q) / _spread(truth), rel=0.05)
    assert np.nanmedian(to_tilly.residual) < 0.1 * _spread(Q)
    D = X_st - X_st[frame]
    Y = transfer_displacements(D, to_tilly.similarity)
    assert Y.shape == D.shape and np.nanmax(np.abs(Y)) < 2.0  # cm: lip motion, not head motion


def _spread(X):
    return np.sqrt(((X - X.mean(axis=0)) ** 2).sum(axis=1).mean())


def test_labels_with_a_subject_prefix_and_extra_markers(characters):
    actor = characters["actor"]
    labels = ["Actor1:" + s for s in actor.sites.labels] + ["Actor1:Hat"]
    points = np.vstack([actor.site_neutral() * 10, [[0.0, 300.0, 0.0]]])
    with pytest.warns(CorrespondenceWarning, match="'Actor1:Hat'"):
        emb = correspond(capture_of(points, labels), actor)
    assert emb.method == "labels" and len(emb) == 40 and list(emb.markers) == list(range(40))
    assert set(MARKER_SET) <= {label.split(":")[1] for label in emb.labels}


# -- (b) dense vertex tracks ----------------------------------------------------------------
@pytest.mark.parametrize("quads", [False, True])
def test_vertex_labels_on_a_grid_rig(quads):
    rig = grid_rig(4, quads=quads)
    order = np.random.default_rng(4).permutation(rig.n_verts)[:17]
    labels = [f"v{i}" for i in order]
    emb = match_vertices(labels, rig)
    assert emb.bary.shape == (17, rig.F.shape[1]) and set(np.unique(emb.bary)) == {0.0, 1.0}
    np.testing.assert_allclose(emb.neutral(rig), rig.V[order])
    np.testing.assert_allclose(emb.basis(rig).reshape(17, 3, -1).transpose(2, 0, 1), rig.B[:, order])
    np.testing.assert_allclose(embedding_basis(rig, emb.faces, emb.bary), emb.basis(rig))


def test_vertex_labels_on_the_ict_rig(ict):
    rig, lower, _ = ict
    R = Rotation.from_euler("xyz", [5, -10, 3], degrees=True).as_matrix()
    w = np.zeros(rig.n_controls)
    w[rig.index("jawOpen")] = 0.4
    frames = np.stack([rig.V[lower], rig.evaluate(w)[lower]]) * 10  # mm
    frames = moved(frames, R, t=[0, 1600, 0])
    frames[:, ::10] = np.nan  # 10% of the points missing
    cap = Capture(frames, [f"v{i}" for i in lower], 60.0, "mm")
    emb = correspond(cap, rig, neutral=0)
    assert emb.method == "vertices" and len(emb) == len(lower)
    np.testing.assert_allclose(emb.basis(rig).reshape(len(lower), 3, -1).transpose(2, 0, 1), rig.B[:, lower])
    assert emb.similarity.s == pytest.approx(0.1) and np.allclose(emb.similarity.R, R.T)
    seen = ~np.isnan(frames[1, :, 0])
    D = transfer_displacements(frames[1] - frames[0], emb.similarity)
    np.testing.assert_allclose(D[seen], (emb.basis(rig) @ w).reshape(-1, 3)[seen], atol=1e-9)
    assert np.nanmax(emb.residual) < 1e-9


# -- (c) closest point on another topology ---------------------------------------------------
def _sampled(rig, n, seed, faces=None):
    """Points sampled on the rig's triangulated surface, with their exact rig deltas."""
    T = triangulate(rig.F)
    if faces is not None:
        T = T[faces]
    L, tri, X = igl.random_points_on_mesh(n, rig.V, T, seed)
    deltas = np.einsum("nc,kncd->knd", L, rig.B[:, T[tri]])
    return X, deltas


def test_closest_point_recovers_a_character_resampled_and_moved(characters):
    tilly = characters["tilly"]
    X, deltas = _sampled(tilly, 600, 5)
    R = Rotation.random(random_state=6).as_matrix()
    emb = closest_point(moved(X, R, 1.3, [5, -2, 7]), tilly)  # no correspondences at all
    assert emb.similarity.s == pytest.approx(1 / 1.3, rel=1e-9)
    np.testing.assert_allclose(emb.similarity.R, R.T, atol=1e-9)
    assert emb.residual.max() < 1e-9
    np.testing.assert_allclose(emb.neutral(tilly), X, atol=1e-9)  # points land where they were sampled
    np.testing.assert_allclose(emb.basis(tilly).reshape(600, 3, -1).transpose(2, 0, 1), deltas, atol=1e-9)
    noisy = moved(X + np.random.default_rng(14).normal(scale=0.02, size=X.shape), R, 1.3, [5, -2, 7])
    emb = closest_point(noisy, tilly)
    error = np.linalg.norm(emb.neutral(tilly) - X, axis=1)
    assert np.sqrt((error ** 2).mean()) < 0.02 * np.sqrt(3) and emb.similarity.s == pytest.approx(1 / 1.3, rel=2e-3)


def test_closest_point_on_the_ict_lower_face(ict):
    rig, lower, landmarks = ict
    inside = np.zeros(rig.n_verts, bool)
    inside[lower] = True
    faces = np.flatnonzero(inside[triangulate(rig.F)].all(axis=1))
    X, deltas = _sampled(rig, 1500, 7, faces)
    R = Rotation.random(random_state=8).as_matrix()
    anchors = landmarks[inside[landmarks]]  # the 68-landmark set's chin, mouth and jaw points
    points = moved(np.vstack([X, rig.V[anchors]]), R, 1.2, [30, 100, -4])
    # with landmarks: Umeyama on them, then ICP on all points
    emb = closest_point(points, rig, anchors=(np.arange(1500, 1500 + len(anchors)), rig.V[anchors]))
    np.testing.assert_allclose(emb.neutral(rig)[:1500], X, atol=1e-8)
    np.testing.assert_allclose(emb.basis(rig)[:4500].reshape(1500, 3, -1).transpose(2, 0, 1), deltas, atol=1e-8)
    # without landmarks, told which region the points cover
    emb = closest_point(points[:1500], rig, region=lower)
    np.testing.assert_allclose(emb.neutral(rig), X, atol=1e-8)
    # with 0.2 mm of marker noise the sites are off by about the noise along the surface
    noisy = points + np.random.default_rng(13).normal(scale=0.02 * 1.2, size=points.shape)
    emb = closest_point(noisy, rig, anchors=(np.arange(1500, 1500 + len(anchors)), rig.V[anchors]))
    error = np.linalg.norm(emb.neutral(rig)[:1500] - X, axis=1)
    assert np.sqrt((error ** 2).mean()) < 0.02 * np.sqrt(3) and emb.similarity.s == pytest.approx(1 / 1.2, rel=2e-3)
    assert np.median(emb.residual) < 0.02
    # the same through correspond: a capture in mm, landmarks named by label
    labels = [f"p{i}" for i in range(1500)] + [f"lm{v}" for v in anchors]
    cap = capture_of(points * 10, labels)
    emb = correspond(cap, rig, method="closest", landmarks={f"lm{v}": int(v) for v in anchors})
    assert emb.similarity.s == pytest.approx(0.1 / 1.2, rel=1e-9)
    np.testing.assert_allclose(emb.neutral(rig)[:1500], X, atol=1e-8)
    with pytest.raises(CaptureError, match="landmark 'nose' is neither a capture label nor a marker index"):
        correspond(cap, rig, method="closest", landmarks={"nose": 5})
    with pytest.raises(CaptureError, match="landmark 'p0' names vertex 99999"):
        correspond(cap, rig, method="closest", landmarks={"p0": 99999})


def test_closest_point_warns_when_points_match_no_surface(characters):
    tilly = characters["tilly"]
    blob = np.random.default_rng(10).normal(scale=4.0, size=(300, 3))  # a cloud, not a face
    with pytest.warns(CorrespondenceWarning, match="changed the scale .* probably do not match"):
        closest_point(blob, tilly)
    X, _ = _sampled(tilly, 300, 11)
    off = X + np.random.default_rng(12).normal(scale=0.5, size=X.shape)  # 5 mm off the surface
    with pytest.warns(CorrespondenceWarning, match="alignment looks poor: median distance"):
        closest_point(off, tilly)


def test_correspond_closest_point_route_end_to_end(characters):
    tilly = characters["tilly"]
    X, deltas = _sampled(tilly, 300, 9)
    R = Rotation.from_euler("xyz", [10, 20, -5], degrees=True).as_matrix()
    raw = moved(X * 10, R, 1.1, [0, 1650, 0])  # mm, a slightly larger face, another head pose
    raw[[3, 50]] = np.nan                       # missing from the neutral: left out, with a warning
    cap = capture_of(raw, [f"p{i}" for i in range(300)])
    with pytest.warns(CorrespondenceWarning, match="'p3', 'p50'"):
        emb = correspond(cap, tilly, method="closest")
    keep = np.setdiff1d(np.arange(300), [3, 50])
    assert emb.method == "closest" and list(emb.markers) == list(keep)
    assert emb.similarity.s == pytest.approx(0.1 / 1.1, rel=1e-9)
    np.testing.assert_allclose(emb.similarity.apply(raw[keep]), X[keep], atol=1e-8)
    np.testing.assert_allclose(emb.basis(tilly).reshape(298, 3, -1).transpose(2, 0, 1), deltas[:, keep], atol=1e-8)
    # site labels in such a capture anchor the alignment
    both = np.vstack([raw[keep], moved(tilly.site_neutral() * 10, R, 1.1, [0, 1650, 0])])
    labels = [f"p{i}" for i in keep] + list(tilly.sites.labels)
    emb = correspond(capture_of(both, labels), tilly, method="closest")
    assert emb.similarity.s == pytest.approx(0.1 / 1.1, rel=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing left out, nothing poor
        correspond(capture_of(both, labels), tilly, method="closest")


def test_embedding_converts_to_rig_sites(characters):
    actor = characters["actor"]
    emb = match_labels(actor.sites.labels[:5], actor)
    sites = emb.sites
    assert sites.labels == actor.sites.labels[:5]
    assert isinstance(emb, Embedding) and len(emb) == 5
    np.testing.assert_allclose(sites.bary, actor.sites.bary[:5])
