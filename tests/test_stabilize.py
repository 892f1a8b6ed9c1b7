from types import SimpleNamespace

import igl
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from crossmap.characters import HEAD_RIGID_MARKERS, load_character
from crossmap.errors import CaptureError, CrossmapError
from crossmap.core.rig import Rig
from crossmap.maths.robust import LOSSES, _leverage, robust_loss, robust_rigid_transform, robust_confidence
from crossmap.maths.poses import HeadPoses, interpolate_poses
from crossmap.errors import StabilizeWarning
from crossmap.headframe.stabilize import choose_reference, stabilize
from crossmap.markers.correspond import head_rigid_markers
from crossmap.core.rig import head_rigid_sites, head_rigid_vertices, unmoved_vertices
from crossmap.maths.rigid import rigid_transform

from fixtures import grid_rig


NOISE_MM = 0.2  # the virtual actor's marker noise (per coordinate)


def rotation_angle(Ra, Rb) -> np.ndarray:
    """Angle (radians) of Ra Rbᵀ."""
    return Rotation.from_matrix(np.asarray(Ra) @ np.swapaxes(Rb, -1, -2)).magnitude()


def head_markers(rng, n=6):
    """A head-sized configuration of rigid markers in mm (forehead, nose bridge, temples)."""
    base = np.array([[0, 85, 80], [30, 80, 72], [-30, 80, 72], [0, 40, 95], [70, 45, 30], [-70, 45, 30],
                     [0, 110, 20], [40, 100, -10]], dtype=float)[:n]
    return base + rng.normal(scale=1.0, size=base.shape)


def moving_head(rng, n_frames, ref):
    """Smooth head motion of a few degrees and mm: (R, t) per frame."""
    f = np.arange(n_frames)
    angles = np.column_stack([3 * np.sin(0.05 * f), 2 * np.sin(0.031 * f + 1), 1.5 * np.cos(0.043 * f)])
    R = Rotation.from_euler("YXZ", angles, degrees=True).as_matrix()
    t = np.column_stack([4 * np.sin(0.02 * f), 1650 + 3 * np.cos(0.027 * f), 2 * np.sin(0.05 * f)])
    return R, t


# -- bad input ------------------------------------------------------------------------------
def test_rigid_transform_rejects_bad_input():
    P = np.zeros((5, 3))
    with pytest.raises(CrossmapError, match=r"\(\.\.\., n_points, 3\)"):
        rigid_transform(np.zeros((5, 2)), np.zeros((5, 2)))
    with pytest.raises(CrossmapError, match="confidence must broadcast"):
        rigid_transform(P, P, np.ones(4))
    with pytest.raises(CrossmapError, match="finite and >= 0"):
        rigid_transform(P, P, -np.ones(5))
    with pytest.raises(CrossmapError, match="loss must be one of huber, tukey, geman-mcclure"):
        robust_confidence(np.ones(3), "cauchy")
    with pytest.raises(CrossmapError, match="tuning constant c must be > 0"):
        robust_confidence(np.ones(3), "tukey", c=0)
    with pytest.raises(CrossmapError, match="max_iter must be >= 1"):
        robust_rigid_transform(P, P, max_iter=0)
    with pytest.raises(CrossmapError, match="reject must be > 0"):
        robust_rigid_transform(P, P, reject=-1)


def test_stabilize_rejects_bad_input():
    X = np.random.default_rng(0).normal(size=(10, 6, 3))
    with pytest.raises(CaptureError, match=r"X must be \(n_frames, n_markers, 3\)"):
        stabilize(X[..., :2], 0, [0, 1, 2])
    with pytest.raises(CaptureError, match="at least 3 head-rigid markers, got 2"):
        stabilize(X, 0, [0, 1])
    with pytest.raises(CaptureError, match=r"outside \[0, 6\)"):
        stabilize(X, 0, [0, 1, 6])
    with pytest.raises(CaptureError, match="repeats a marker"):
        stabilize(X, 0, [0, 1, 1])
    with pytest.raises(CaptureError, match="1-D array of marker indices"):
        stabilize(X, 0, [0.0, 1.0, 2.0])
    with pytest.raises(CaptureError, match=r"reference frame must be an integer in \[0, 10\), got 10"):
        stabilize(X, 10, [0, 1, 2])
    with pytest.raises(CaptureError, match=r"reference positions must be \(6, 3\)"):
        stabilize(X, np.zeros((5, 3)), [0, 1, 2])
    Y = X.copy()
    Y[4, :2] = np.nan
    with pytest.raises(CaptureError, match="the reference shows only 1 of the 3 head-rigid markers"):
        stabilize(Y, 4, [0, 1, 2])
    Y[:, 0] = np.nan
    with pytest.raises(CaptureError, match="no frame shows 3 of the 3 head-rigid markers"):
        stabilize(Y, None, [0, 1, 2])
    with pytest.raises(CaptureError, match="no frame has a head pose"):
        interpolate_poses(np.full((3, 3, 3), np.nan), np.zeros((3, 3)), np.zeros(3, bool))


# -- weighted Kabsch / Umeyama --------------------------------------------------------------
def test_rigid_transform_recovers_known_motions_batched():
    rng = np.random.default_rng(1)
    P = rng.normal(size=(7, 3))
    R_true = Rotation.random(20, random_state=2).as_matrix()
    t_true = rng.normal(scale=10, size=(20, 3))
    Q = np.einsum("fij,nj->fni", R_true, P) + t_true[:, None]
    R, t = rigid_transform(P, Q)  # P broadcasts against 20 frames
    assert R.shape == (20, 3, 3) and t.shape == (20, 3)
    np.testing.assert_allclose(R, R_true, atol=1e-12)
    np.testing.assert_allclose(t, t_true, atol=1e-11)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    R, t, s = rigid_transform(P, 2.5 * Q, scale=True)
    np.testing.assert_allclose(s, 2.5, rtol=1e-12)
    np.testing.assert_allclose(R, R_true, atol=1e-12)
    np.testing.assert_allclose(t, 2.5 * t_true, atol=1e-10)


def test_rigid_transform_matches_scipy_align_vectors_and_igl_procrustes():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(12, 3))
    R0 = Rotation.random(random_state=4).as_matrix()
    Q = P @ R0.T + [1.0, -2.0, 0.5] + rng.normal(scale=0.2, size=P.shape)
    w = rng.uniform(0.2, 2.0, size=12)
    for weights in (None, w):
        R, t = rigid_transform(P, Q, weights)
        ww = np.ones(12) if weights is None else w
        mp, mq = ww @ P / ww.sum(), ww @ Q / ww.sum()
        ref, _ = Rotation.align_vectors(Q - mq, P - mp, weights=ww)
        np.testing.assert_allclose(R, ref.as_matrix(), atol=1e-10)
        np.testing.assert_allclose(t, mq - R @ mp, atol=1e-10)
    # Umeyama with scale against libigl's Procrustes (row vectors: Y ≈ s X R + t)
    R, t, s = rigid_transform(P, 1.7 * Q, scale=True)
    s_igl, R_igl, t_igl = igl.procrustes(P, 1.7 * Q, True, False)
    np.testing.assert_allclose(s, s_igl, rtol=1e-10)
    np.testing.assert_allclose(R, R_igl.T, atol=1e-10)
    np.testing.assert_allclose(t, t_igl, atol=1e-9)


def test_rigid_transform_never_returns_a_reflection():
    rng = np.random.default_rng(5)
    P = rng.normal(size=(10, 3))
    mirrored = P * [-1.0, 1.0, 1.0]  # the best orthogonal map is the reflection itself
    R, t = rigid_transform(P, mirrored)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    ref, _ = Rotation.align_vectors(mirrored - mirrored.mean(0), P - P.mean(0))
    np.testing.assert_allclose(R, ref.as_matrix(), atol=1e-10)
    # ... and it is the best proper rotation: no nearby rotation does better
    cost = ((P @ R.T + t - mirrored) ** 2).sum()
    for dR in Rotation.from_rotvec(1e-3 * rng.normal(size=(20, 3))).as_matrix():
        Rp = dR @ R
        tp = mirrored.mean(0) - Rp @ P.mean(0)
        assert ((P @ Rp.T + tp - mirrored) ** 2).sum() >= cost - 1e-12


def test_rigid_transform_degenerate_and_missing_points():
    rng = np.random.default_rng(6)
    line = np.outer(np.linspace(0, 1, 5), [1.0, 2.0, 3.0])
    R, t = rigid_transform(line, line + 1.0)
    assert np.isnan(R).all() and np.isnan(t).all()
    P = rng.normal(size=(6, 3))
    assert np.isnan(rigid_transform(P[:2], P[:2])[0]).all()
    R0 = Rotation.random(random_state=7).as_matrix()
    Q = P @ R0.T + 3.0 + rng.normal(scale=0.05, size=P.shape)
    Qn = Q.copy()
    Qn[[1, 4]] = np.nan  # missing markers have weight 0
    R, t = rigid_transform(P, Qn)
    Rs, ts = rigid_transform(P[[0, 2, 3, 5]], Q[[0, 2, 3, 5]])
    np.testing.assert_allclose(R, Rs, atol=1e-12)
    np.testing.assert_allclose(t, ts, atol=1e-12)


# -- robust reweighting ---------------------------------------------------------------------
@pytest.mark.parametrize("loss", sorted(LOSSES))
def test_robust_confidence_is_the_loss_derivative_over_u(loss):
    u = np.linspace(0.05, 12, 400)
    h = 1e-6
    dρ = (robust_loss(u + h, loss) - robust_loss(u - h, loss)) / (2 * h)
    np.testing.assert_allclose(dρ, u * robust_confidence(u, loss), atol=1e-6)
    assert robust_confidence(np.array([0.0]), loss)[0] == 1.0
    assert robust_confidence(np.array([np.nan]), loss)[0] == 0.0
    assert ((robust_confidence(u, loss) >= 0) & (robust_confidence(u, loss) <= 1)).all()


def test_leverage_matches_the_hat_matrix_of_the_linearized_fit():
    rng = np.random.default_rng(8)
    P = rng.normal(size=(7, 3)) * [3, 2, 1]
    w = rng.uniform(0.5, 2, size=7)
    for scale in (False, True):
        pc = P - w @ P / w.sum()
        cols = []
        for p in pc:  # residual of point i w.r.t. (rotation vector, translation, scale)
            J = np.hstack([-np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]]), np.eye(3)])
            cols.append(np.hstack([J, p[:, None]]) if scale else J)
        J = np.vstack(cols)
        Wd = np.repeat(w, 3)
        H = J @ np.linalg.solve(J.T @ (Wd[:, None] * J), J.T * Wd)
        expected = np.array([np.trace(H[3 * i:3 * i + 3, 3 * i:3 * i + 3]) / 3 for i in range(7)])
        np.testing.assert_allclose(_leverage(P[None], w[None], scale)[0], expected, atol=1e-12)
        assert np.isclose(expected.sum(), (7 if scale else 6) / 3)


def test_robust_fit_is_plain_least_squares_on_clean_and_exact_data():
    rng = np.random.default_rng(9)
    ref = head_markers(rng)
    R_true, t_true = moving_head(rng, 200, ref)
    X = np.einsum("fij,nj->fni", R_true, ref) + t_true[:, None]
    exact = robust_rigid_transform(ref, X)
    assert rotation_angle(exact.R, R_true).max() < 1e-12
    np.testing.assert_allclose(exact.t, t_true, atol=1e-9)
    noisy = X + rng.normal(scale=NOISE_MM, size=X.shape)
    fit = robust_rigid_transform(ref, noisy, pooled=True)
    R, t = rigid_transform(ref, noisy)
    np.testing.assert_allclose(fit.R, R, atol=1e-12)  # nothing beyond 7σ: the plain fit exactly
    np.testing.assert_allclose(fit.confidence, 1.0)


def test_one_sliding_marker_does_not_drag_the_head():
    rng = np.random.default_rng(10)
    ref = head_markers(rng)
    n = 300
    R_true, t_true = moving_head(rng, n, ref)
    X = np.einsum("fij,nj->fni", R_true, ref) + t_true[:, None] + rng.normal(scale=NOISE_MM, size=(n, 6, 3))
    slide = np.clip((np.arange(n) - 100) / 100, 0, 1)[:, None] * [0.0, 10.0, -4.0]  # skin creeping up to 11 mm
    X[:, 1] += slide
    good = [0, 2, 3, 4, 5]
    err = {}
    for name, (R, t) in {
        "plain": rigid_transform(ref, X),
        "oracle": rigid_transform(ref[good], X[:, good]),  # told which marker slid
        **{loss: robust_rigid_transform(ref, X, loss=loss, pooled=True)[:2] for loss in LOSSES},
    }.items():
        err[name] = np.degrees(rotation_angle(R, R_true))[200:].mean()
    assert err["plain"] > 5 * err["oracle"]
    for loss in LOSSES:
        assert err[loss] < 1.1 * err["oracle"], (loss, err)
    fit = robust_rigid_transform(ref, X, pooled=True)
    assert (fit.confidence[200:, 1] == 0).all() and (fit.confidence[200:, good] == 1).all()


def test_dropouts_get_weight_zero_and_a_swap_is_rejected():
    rng = np.random.default_rng(11)
    ref = head_markers(rng, 8)
    n = 100
    R_true, t_true = moving_head(rng, n, ref)
    X = np.einsum("fij,nj->fni", R_true, ref) + t_true[:, None] + rng.normal(scale=NOISE_MM, size=(n, 8, 3))
    X[rng.uniform(size=(n, 8)) < 0.25] = np.nan  # a quarter of the markers missing
    X[40:60, [2, 5]] = X[40:60, [5, 2]]          # two labels swapped for 20 frames
    fit = robust_rigid_transform(ref, X, pooled=True)
    missing = np.isnan(X[..., 0])
    assert (fit.confidence[missing] == 0).all() and np.isnan(fit.residuals[missing]).all()
    swapped = ~missing[40:60, 2] & ~missing[40:60, 5]
    assert (fit.confidence[40:60][swapped][:, [2, 5]] == 0).all()
    good = ~missing
    good[40:60, 2] = good[40:60, 5] = False
    oracle = rigid_transform(ref, X, good * 1.0)[0]  # told which markers to trust
    clear = good.sum(axis=1) >= 4 + (good.sum(axis=1) < (~missing).sum(axis=1))  # a clean majority
    np.testing.assert_allclose(fit.R[clear], oracle[clear], atol=1e-12)
    assert clear[40:60][swapped].sum() >= 5  # the swap was seen and survived


# -- interpolation and stabilization ----------------------------------------------------------
def test_interpolate_poses_is_exact_for_constant_rate_motion():
    n = 30
    rotvec = np.outer(np.arange(n), [0.01, 0.02, -0.015])  # constant angular velocity
    R = Rotation.from_rotvec(rotvec).as_matrix()
    t = np.outer(np.arange(n), [1.0, -0.5, 0.25])
    valid = np.ones(n, bool)
    valid[[0, 1, 10, 11, 12, 20, 29]] = False
    R_in, t_in = R.copy(), t.copy()
    R_in[~valid], t_in[~valid] = np.nan, np.nan
    poses = interpolate_poses(R_in, t_in, valid)
    inner = ~valid & (np.arange(n) > 1) & (np.arange(n) < 29)
    np.testing.assert_allclose(poses.R[inner], R[inner], atol=1e-12)
    np.testing.assert_allclose(poses.t[inner], t[inner], atol=1e-12)
    np.testing.assert_allclose(poses.R[[0, 1]], R[[2, 2]], atol=1e-12)  # held at the ends
    np.testing.assert_allclose(poses.t[29], t[28], atol=1e-12)


def test_stabilize_interpolates_frames_without_three_rigid_markers():
    rng = np.random.default_rng(12)
    ref = head_markers(rng, 5)
    face = rng.normal(scale=20, size=(4, 3)) + [0, 0, 90]
    n = 120
    R_true, t_true = moving_head(rng, n, ref)
    pts = np.vstack([ref, face])
    X = np.einsum("fij,nj->fni", R_true, pts) + t_true[:, None] + rng.normal(scale=0.05, size=(n, 9, 3))
    X[50:56, 1:5] = np.nan  # only one rigid marker left
    X[80, [0, 1]] = np.nan  # three left: still fitted
    with pytest.warns(StabilizeWarning, match=r"6 of 120 frames .* interpolated .*frames 50, 51"):
        X_st, poses, diag = stabilize(X, 0, np.arange(5))
    np.testing.assert_array_equal(np.flatnonzero(diag.interpolated), np.arange(50, 56))
    assert np.degrees(rotation_angle(poses.R, R_true @ R_true[0].T)).max() < 0.3
    truth = np.einsum("ij,nj->ni", R_true[0], pts) + t_true[0]
    err = np.linalg.norm(X_st - truth, axis=-1)
    assert np.nanmax(err[~diag.interpolated]) < 0.6 and np.nanmax(err) < 2.0
    assert diag.n_visible[52] == 1 and np.isnan(diag.sigma[52])


def test_stabilize_treats_nearly_collinear_markers_as_too_few():
    rng = np.random.default_rng(16)
    ref = head_markers(rng, 6)
    ref[2] = 0.5 * (ref[0] + ref[1]) + [0.0, 0.0, 0.8]  # 0.8 mm off the line through 0 and 1
    n = 60
    R_true, t_true = moving_head(rng, n, ref)
    X = np.einsum("fij,nj->fni", R_true, ref) + t_true[:, None] + rng.normal(scale=NOISE_MM, size=(n, 6, 3))
    X[20:25, 3:] = np.nan  # left with markers 0, 1, 2: a roll about their line is not observable
    with pytest.warns(StabilizeWarning, match="5 of 60 frames"):
        _, poses, diag = stabilize(X, 0, np.arange(6))
    np.testing.assert_array_equal(np.flatnonzero(diag.interpolated), np.arange(20, 25))
    error = np.degrees(rotation_angle(poses.R, R_true @ R_true[0].T))
    fitted = rigid_transform(X[0], X[20:25])[0]  # a plain fit is finite, and worse
    assert error.max() < 1.0 and np.degrees(rotation_angle(fitted, R_true[20:25] @ R_true[0].T)).max() > 2 * error.max()


def test_stabilize_holds_many_rigid_markers_in_a_narrow_band():
    """A tracker's head-rigid landmarks: a dozen in a band 8 mm across (second principal extent),
    1 mm of noise per coordinate, so 5.7 residual scales: too few for three markers, but twelve pin
    the roll twice as well (the test at three markers rejected every frame here)."""
    rng = np.random.default_rng(5)
    ref = np.column_stack([rng.uniform(-40, 40, 12), rng.uniform(-14, 14, 12), rng.uniform(-3, 3, 12)])
    n = 60
    R_true, t_true = moving_head(rng, n, ref)
    X = np.einsum("fij,nj->fni", R_true, ref) + t_true[:, None] + rng.normal(scale=1.0, size=(n, 12, 3))
    _, poses, diag = stabilize(X, 0, np.arange(12))
    assert not diag.interpolated.any()
    error = np.degrees(rotation_angle(poses.R, R_true @ R_true[0].T))
    assert np.median(error) < 2.5        # the roll's standard error, sigma / (extent sqrt(n)), is 2.9 deg


def test_stabilize_fills_reference_markers_missing_in_the_reference_frame():
    rng = np.random.default_rng(13)
    ref = head_markers(rng, 6)
    n = 80
    R_true, t_true = moving_head(rng, n, ref)
    X = np.einsum("fij,nj->fni", R_true, ref) + t_true[:, None] + rng.normal(scale=0.05, size=(n, 6, 3))
    X[10, 4] = np.nan
    _, poses, diag = stabilize(X, 10, np.arange(6))
    assert diag.reference_frame == 10
    assert diag.confidence[:, 4].sum() > 70  # the marker missing from the reference is used elsewhere
    assert np.degrees(rotation_angle(poses.R, R_true @ R_true[10].T)).max() < 0.2


def test_choose_reference_avoids_frames_where_a_rigid_marker_slid():
    rng = np.random.default_rng(14)
    ref = head_markers(rng)
    R_true, t_true = moving_head(rng, 50, ref)
    X = np.einsum("fij,nj->fni", R_true, ref) + t_true[:, None] + rng.normal(scale=0.05, size=(50, 6, 3))
    X[:40, 2] += [0, 6.0, 0]  # slid in most frames: the median configuration is the slid one...
    X[45, 0] = np.nan
    k = choose_reference(X, np.arange(6))
    assert k < 40  # ... which is what "closest to the median" picks, among fully visible frames
    X[:25, 2] -= [0, 6.0, 0]  # now most frames are clean
    assert choose_reference(X, np.arange(6)) < 25


# -- the virtual actor ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def characters():
    return {name: load_character(name) for name in ("tilly", "actor")}


@pytest.fixture(scope="module")
def actor_take(characters):
    from dam.actor.takes import generate_takes

    actor = characters["actor"]
    take, _ = next(generate_takes(1, 0, characters["tilly"], actor))
    truth_mm = actor.site_positions(take.actor.values) * 10.0
    return take, actor, truth_mm


def site_embedding(labels, rig):
    """Capture markers -> rig sites by label: what ``head_rigid_markers`` reads of an embedding."""
    sites = [rig.sites.labels.index(label) for label in labels]
    return SimpleNamespace(markers=np.arange(len(labels)), faces=rig.sites.faces[sites], bary=rig.sites.bary[sites])


def _error_up_to_one_rigid_transform(X, truth):
    """Per-marker error after the single best rigid alignment of the whole take."""
    R, t = rigid_transform(X.reshape(-1, 3), truth.reshape(-1, 3))
    return np.linalg.norm(X @ R.T + t - truth, axis=-1)


def test_stabilized_actor_matches_ground_truth_up_to_one_rigid_transform(actor_take):
    take, actor, truth = actor_take
    rigid = head_rigid_markers(site_embedding(take.capture.labels, actor), actor)
    assert [take.capture.labels[i] for i in rigid] == list(HEAD_RIGID_MARKERS)
    X_st, poses, diag = stabilize(take.capture.points, None, rigid)
    err = _error_up_to_one_rigid_transform(X_st, truth)
    noise_rms = NOISE_MM * np.sqrt(3)  # of one marker's 3-D position
    rms = np.sqrt(np.nanmean(err ** 2))
    raw_rms = np.sqrt(np.nanmean(_error_up_to_one_rigid_transform(take.capture.points, truth) ** 2))
    assert rms < 2 * noise_rms and raw_rms > 5 * rms, (rms, raw_rms)
    assert np.sqrt(np.nanmean(err[:, rigid] ** 2)) < noise_rms
    assert not diag.interpolated.any() and (diag.confidence[~np.isnan(diag.residuals)] == 1).all()
    assert np.nanmedian(diag.rms) < noise_rms
    np.testing.assert_allclose(poses.R[diag.reference_frame], np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(np.isnan(X_st), np.isnan(take.capture.points))


def test_stabilized_actor_with_a_sliding_forehead_marker(actor_take):
    take, actor, truth = actor_take
    rigid = head_rigid_markers(site_embedding(take.capture.labels, actor), actor)
    X = take.capture.points.copy()
    n = len(X)
    slid = rigid[1]  # Forehead_L creeps up 8 mm over the second half
    X[:, slid] += np.clip((np.arange(n) - n / 2) / (n / 4), 0, 1)[:, None] * [0.0, 8.0, 0.0]
    others = np.setdiff1d(np.arange(X.shape[1]), [slid])

    def rms(R, t):
        X_st = HeadPoses(R, t).remove(X)
        return np.sqrt(np.nanmean(_error_up_to_one_rigid_transform(X_st[:, others], truth[:, others]) ** 2))

    ref = X[0, rigid]
    plain = rms(*rigid_transform(ref, X[:, rigid]))
    keep = np.setdiff1d(rigid, [slid])
    oracle = rms(*rigid_transform(X[0, keep], X[:, keep]))
    _, poses, diag = stabilize(X, 0, rigid)
    robust = rms(poses.R, poses.t)
    assert plain > 2.5 * oracle and robust < 1.05 * oracle, (plain, robust, oracle)
    assert np.argmax(diag.downweighted()) == 1  # the report can name the marker that slid


def test_stabilize_with_dense_vertex_tracks_and_the_unmoved_fallback():
    rig = grid_rig(3, nx=8, ny=7)
    rng = np.random.default_rng(15)
    top = rig.regions["head_rigid"]
    B = rig.B.copy()
    B[:, top] = 0.0
    regions = {k: v for k, v in rig.regions.items() if k != "head_rigid"}
    rig2 = Rig(rig.V, rig.F, B, rig.controls, regions=regions)  # no head_rigid region: unmoved vertices
    np.testing.assert_array_equal(unmoved_vertices(rig2), top)
    np.testing.assert_array_equal(head_rigid_vertices(rig2), top)
    # every vertex tracked, each embedded one-hot on a face that uses it (as match_vertices does)
    face, corner = np.divmod(np.array([np.flatnonzero(rig.F.ravel() == v)[0] for v in range(rig.n_verts)]), 3)
    emb = SimpleNamespace(markers=np.arange(rig.n_verts), faces=face, bary=np.eye(3)[corner])
    rigid = head_rigid_markers(emb, rig2)
    np.testing.assert_array_equal(rigid, top)
    w = rng.uniform(size=(40, 3))
    R_true = Rotation.from_rotvec(np.outer(np.linspace(0, 1, 40), [0.1, -0.2, 0.05])).as_matrix()
    verts = rig2.evaluate(w)
    X = np.einsum("fij,fnj->fni", R_true, verts) + [1.0, 2.0, 3.0]
    X_st, poses, diag = stabilize(X, 0, rigid)
    np.testing.assert_allclose(X_st, verts + [1.0, 2.0, 3.0], atol=1e-10)  # frame 0's pose


def test_head_rigid_sites_of_the_characters(characters):
    for rig in characters.values():
        assert [rig.sites.labels[i] for i in head_rigid_sites(rig)] == list(HEAD_RIGID_MARKERS)
        assert np.abs(rig.site_basis()[:, head_rigid_sites(rig)]).max() == 0.0
