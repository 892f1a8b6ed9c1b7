"""crossmap.mapper.estimator: bad input first, then the estimator contract, ground-truth recovery by each route
(actor = character against the noise oracle, the virtual actor's key faces and training takes,
dense ICT-FaceKit vertex tracks), and the mapper file."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy.linalg import orthogonal_procrustes
from sklearn.base import clone

import crossmap
from crossmap import Capture, CaptureError, CrossmapError, Curves, FormatError
from crossmap import solve as S
from crossmap.characters import HEAD_RIGID_MARKERS, load_character
from crossmap.errors import CorrespondenceWarning
from crossmap.io.keys import KeyFaces
from crossmap.mapper import MAPPER_VERSION, CrossMapper, load_mapper, rig_fingerprint
from crossmap.mapper.geometric import mouth_sites
from crossmap.core.rig import head_rigid_vertices

from crossmap.examples import drive_curves, record

from fixtures import MESHES, grid_rig

NOISE_MM = 0.2


@pytest.fixture(scope="module")
def rigs():
    return load_character("tilly"), load_character("actor")


@pytest.fixture(scope="module")
def takes(rigs):
    from dam.actor.takes import generate_takes

    return [take for take, _ in generate_takes(5, 0, *rigs)]


@pytest.fixture(scope="module")
def keys(rigs):
    from dam.actor.takes import key_poses

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return key_poses(*rigs, np.random.default_rng(5))


def same_face(rig, W, seed, noise=NOISE_MM, missing=0.1):
    """The character's own sites at weights ``W``, captured with head motion, noise and dropouts."""
    return record(rig.site_positions(W), rig.sites.labels, 60.0, np.random.default_rng(seed), noise_mm=noise,
                  missing=missing)


def quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


rmse = lambda a, b: float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))
jitter = lambda w: float(np.mean((w[2:] - 2 * w[1:-1] + w[:-2]) ** 2))


# -- bad input ------------------------------------------------------------------------------
def test_bad_parameters_and_fit_arguments(rigs, takes):
    tilly, _ = rigs
    cap = takes[0].capture
    # scikit-learn's parameter checks (_parameter_constraints), raised as CrossmapError
    for params, match in [({"rig": None}, "'rig' parameter of CrossMapper must be an instance of .*Rig"),
                          ({"route": "magic"}, "'route' parameter .* must be a str among"),
                          ({"l1": -1}, r"'l1' parameter .* must be a float in the range \[0.0, inf\)"),
                          ({"smooth": "lots"}, "'smooth' parameter .* must be"),
                          ({"cv": 1}, r"'cv' parameter .* must be an int in the range \[2, inf\)"),
                          ({"neutral_frame": -2}, "'neutral_frame' parameter"),
                          ({"face": "twin"}, "'face' parameter .* must be a str among"),
                          ({"alphas": [0.0]}, "alphas must be")]:
        with pytest.raises(CrossmapError, match=match):
            CrossMapper(**{"rig": tilly, **params}).fit(cap)
    with pytest.raises(CrossmapError, match="the geometric route fits a Capture"):
        CrossMapper(rig=tilly).fit([cap])
    with pytest.raises(CrossmapError, match="the key-face route fits"):
        CrossMapper(rig=tilly, route="key-face").fit(cap)
    with pytest.raises(CrossmapError, match="paired captures and curves; got 1 captures and 2 curves"):
        CrossMapper(rig=tilly, route="trained").fit([cap], [takes[0].truth, takes[1].truth])
    with pytest.raises(CrossmapError, match="pair 0: the capture has .* frames"):
        CrossMapper(rig=tilly, route="trained").fit([cap], [takes[1].truth])
    with pytest.raises(CaptureError, match="neutral frame 5000 is past the end of the capture"):
        CrossMapper(rig=tilly, neutral_frame=5000).fit(cap)
    mapper = quiet(CrossMapper(rig=tilly).fit, cap)
    with pytest.raises(CaptureError, match="neutral frame 400 is past the end"):
        mapper.set_params(neutral_frame=400).transform(takes[2].capture)  # 314 frames


def test_units_labels_and_head_markers(rigs, takes, keys):
    tilly, actor = rigs
    cap = takes[0].capture
    as_cm = Capture(cap.points, cap.labels, cap.fps, "cm")  # numbers in mm, header says cm
    with pytest.raises(CaptureError, match=r"1\dx too large for the header's units \('cm'\).*look like 'mm'"):
        CrossMapper(rig=tilly).fit(as_cm)
    mapper = quiet(CrossMapper(rig=tilly, route="key-face").fit, *keys)
    as_m = Capture(cap.points, cap.labels, cap.fps, "m")
    with pytest.raises(CaptureError, match=r"the capture spreads .* 1,0\d\dx too large"):
        mapper.transform(as_m)
    renamed = Capture(cap.points, [f"x{i}" for i in range(cap.n_markers)], cap.fps, "mm")
    with pytest.raises(CaptureError, match="no capture label matches a marker the key-face capture knows.*label map"):
        mapper.transform(renamed)
    clash = Capture(cap.points, ["A:" + cap.labels[1], *cap.labels[1:]], cap.fps, "mm")
    with pytest.raises(CaptureError, match="both name marker 'ULip_L1'"):
        mapper.transform(clash)
    extra = Capture(np.concatenate([cap.points, cap.points[:, :1]], axis=1), [*cap.labels, "Hat"], cap.fps, "mm")
    with pytest.warns(CorrespondenceWarning, match="does not know are ignored: 'Hat'"):
        mapper.transform(extra)
    fewer = cap.select(cap.labels[2:])
    with pytest.warns(CorrespondenceWarning, match="missing from the capture .* 'ULip_C', 'ULip_L1'"):
        mapper.transform(fewer)
    with pytest.raises(CaptureError, match="head markers not among the capture's markers: Nose"):
        CrossMapper(rig=tilly, head_markers=["Nose", "Temple_L", "Temple_R"]).fit(cap)
    with pytest.raises(CaptureError, match="2 head-rigid markers found; stabilization needs 3"):
        CrossMapper(rig=tilly, route="key-face", head_markers=["Temple_L", "Temple_R"]).fit(*keys)


def test_keys_naming_unknown_controls_or_frames_past_the_end(rigs, keys):
    tilly, _ = rigs
    capture, faces = keys
    bad = KeyFaces(faces.neutral, {**faces.controls, "eyeBlink_L": (0, 3)}, faces.capture, faces.fps)
    with pytest.raises(CrossmapError, match="key faces name controls the rig lacks: eyeBlink_L"):
        CrossMapper(rig=tilly, route="key-face").fit(capture, bad)
    late = KeyFaces(faces.neutral, {"jawOpen": (capture.n_frames - 2, capture.n_frames + 5)}, None, faces.fps)
    with pytest.raises(CrossmapError, match="key-face frames past the capture's end .*: jawOpen"):
        CrossMapper(rig=tilly, route="key-face").fit(capture, late)
    with pytest.raises(CaptureError, match="written for 30 fps but the capture is at 60"):
        CrossMapper(rig=tilly, route="key-face").fit(capture, KeyFaces(faces.neutral, faces.controls, None, 30.0))


def test_all_nan_frames_and_too_few_markers_are_flagged_and_filled(rigs, takes):
    tilly, _ = rigs
    W = takes[0].truth.values
    cap, _ = same_face(tilly, W, 3, missing=0.0)
    X = cap.points.copy()
    X[100:104] = np.nan                                  # nothing seen
    moving = [i for i, label in enumerate(cap.labels) if label not in HEAD_RIGID_MARKERS]
    X[200:206, moving[5:]] = np.nan                      # 5 moving markers (15 rows) for 16 controls
    gappy = Capture(X, cap.labels, cap.fps, "mm")
    with pytest.warns(S.UnderdeterminedWarning, match="frames .* see too few markers"):
        result = quiet_but(S.UnderdeterminedWarning, CrossMapper(rig=tilly).fit(gappy).retarget, gappy)
    flagged = np.flatnonzero(result.solution.flagged)
    assert set(range(100, 104)) <= set(flagged) and set(range(200, 206)) <= set(flagged)
    assert np.isfinite(result.curves.values).all()
    # filled from the temporal terms: close to the truth even where nothing was seen
    assert rmse(result.curves.values[100:104], W[100:104]) < 0.1
    from crossmap.retarget.report import summary
    info = summary(result, route="geometric")
    assert info["frames_without_markers"] == [100, 101, 102, 103] and 200 in info["flagged_frames"]


def quiet_but(category, fn, *args):
    """Call ``fn`` showing only warnings of ``category`` (the stabilizer's are expected here)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        warnings.simplefilter("always", category)
        return fn(*args)


# -- the estimator contract ------------------------------------------------------------------
def test_sklearn_contract(rigs, takes):
    tilly, _ = rigs
    m = CrossMapper(rig=tilly, l1=0.01, smooth=0)
    assert m.get_params()["l1"] == 0.01 and m.get_params()["rig"] is tilly
    twin = clone(m)
    assert twin.get_params()["l1"] == 0.01 and not hasattr(twin, "basis_")
    assert m.set_params(l2=0.5) is m and m.l2 == 0.5
    from sklearn.exceptions import NotFittedError
    with pytest.raises(NotFittedError):
        m.transform(takes[0].capture)
    assert quiet(m.fit, takes[0].capture) is m
    learned = [k for k in vars(m) if k.endswith("_")]
    assert {"basis_", "labels_", "reference_", "solved_", "rig_fingerprint_"} <= set(learned)
    curves = quiet(m.transform, takes[0].capture)
    assert isinstance(curves, Curves) and curves.controls == tilly.controls and curves.fps == 60.0
    assert (curves.values >= tilly.ranges[:, 0]).all() and (curves.values <= tilly.ranges[:, 1]).all()


# -- actor = character -----------------------------------------------------------------------
def test_actor_equals_character_without_noise(rigs, takes):
    tilly, _ = rigs
    W = np.concatenate([t.truth.values for t in takes[:2]])
    cap, _ = same_face(tilly, W, 1, noise=0.0)
    mapper = quiet(CrossMapper(rig=tilly).fit, cap)
    assert mapper.face_ == "same" and mapper.method_ == "labels"
    result = quiet(mapper.retarget, cap)
    assert rmse(result.curves.values, W) <= 0.005
    assert np.nanmax(result.residuals) < 1e-3  # cm


def test_actor_equals_character_against_the_noise_oracle(rigs, takes):
    tilly, _ = rigs
    W = np.concatenate([t.truth.values for t in takes])       # 1,820 frames
    cap, (R, t) = same_face(tilly, W, 2)
    # the oracle: per-frame bounded least squares at the true head pose and correspondence
    truth_frame = np.einsum("nji,nmj->nmi", R, cap.points - t[:, None]) / 10.0
    A = tilly.site_basis().transpose(1, 2, 0).reshape(-1, tilly.n_controls)
    oracle = quiet(S.solve_frames, S.precompute(A, 0, 1), (truth_frame - tilly.site_neutral()).reshape(len(W), -1)).w
    per_frame = quiet(CrossMapper(rig=tilly, smooth=0).fit(cap).retarget, cap)
    default = quiet(CrossMapper(rig=tilly).fit(cap).retarget, cap)
    e_oracle, e_frame, e_take = rmse(oracle, W), rmse(per_frame.curves.values, W), rmse(default.curves.values, W)
    assert e_frame <= 1.1 * e_oracle, (e_frame, e_oracle)
    assert e_take <= 0.7 * e_oracle, (e_take, e_oracle)
    assert jitter(default.curves.values) <= 0.5 * jitter(per_frame.curves.values)
    # the rig expresses this motion: the marker residual is the injected noise (3-D RMS) or less
    injected = NOISE_MM * np.sqrt(3)
    for result in (per_frame, default):
        assert np.sqrt(np.nanmean(result.residuals ** 2)) * 10 <= 1.5 * injected


def test_face_auto_tells_the_actor_from_the_character(rigs, takes):
    tilly, _ = rigs
    mapper = quiet(CrossMapper(rig=tilly).fit, takes[0].capture)    # actor markers on tilly
    assert mapper.face_ == "other" and mapper.space_ == "character"
    assert mapper.scales_[0] == pytest.approx(mapper.scales_[-1]) and 0.5 < mapper.scales_[0] < 2
    scaled = quiet(CrossMapper(rig=tilly, region_scale=True).fit, takes[0].capture)
    assert len(np.unique(scaled.scales_)) == 2                       # the mouth has a scale of its own


# -- key faces -------------------------------------------------------------------------------
def test_key_faces_reproduce_their_own_holds(rigs, keys):
    tilly, actor = rigs
    capture, faces = keys
    mapper = quiet(CrossMapper(rig=tilly, route="key-face", smooth=0).fit, capture, faces)
    assert mapper.space_ == "actor" and mapper.basis_.shape == (120, len(faces.controls))
    result = quiet(mapper.retarget, capture)
    for name, (a, b) in faces.controls.items():
        k = tilly.index(name)
        held = result.curves.values[a + 2:b - 1, k]  # inside the hold, away from the head-pose smoothing's ends
        assert np.median(held) == pytest.approx(1.0, abs=0.1), name
    n0, n1 = faces.neutral
    assert np.median(result.curves.values[n0 + 2:n1 - 1], axis=0).max() < 0.1


def test_controls_without_a_key_face_stay_at_their_lower_bound(rigs, keys, takes):
    tilly, _ = rigs
    capture, faces = keys
    some = KeyFaces(faces.neutral, {k: v for k, v in faces.controls.items() if k != "cheekPuff"}, None, faces.fps)
    with pytest.warns(UserWarning, match="no key face for controls cheekPuff: they stay at their lower bound"):
        mapper = CrossMapper(rig=tilly, route="key-face").fit(capture, some)
    result = quiet(mapper.retarget, takes[0].capture)
    assert result.unsolved == ("cheekPuff",)
    assert (result.curves["cheekPuff"] == tilly.ranges[tilly.index("cheekPuff"), 0]).all()


# -- trained ---------------------------------------------------------------------------------
def test_trained_route_learns_the_rig_when_actor_equals_character(rigs, takes):
    tilly, _ = rigs
    pairs = [(same_face(tilly, t.truth.values, 10 + i, noise=0.0, missing=0.02)[0], t.truth) for i, t in
             enumerate(takes[:4])]
    mapper = quiet(CrossMapper(rig=tilly, route="trained").fit, *zip(*pairs))
    A = tilly.site_basis().transpose(1, 2, 0).reshape(-1, tilly.n_controls)[:, mapper.solved_]
    order = [tilly.sites.labels.index(label) for label in mapper.labels_]
    A = A.reshape(40, 3, -1)[order]
    # noise-free, the learned forward map moves the markers as the rig's sites move (in the head
    # frame of the first take's reference frame). Not column for column: the virtual actor drives
    # mouthRollLower, mouthShrugLower and jawForward in a fixed ratio, so only their sum is learned.
    test = takes[4]
    learned = mapper.basis_.reshape(40, 3, -1)
    R, _ = orthogonal_procrustes(A.transpose(0, 2, 1).reshape(-1, 3), learned.transpose(0, 2, 1).reshape(-1, 3))
    w = test.truth.values[:, mapper.solved_]
    moved, true = np.einsum("mik,tk->tmi", learned, w), np.einsum("ij,mik,tk->tmj", R, A, w)
    assert np.abs(moved - true).max() < 0.01 * np.abs(true).max()
    cap, _ = same_face(tilly, test.truth.values, 20, noise=0.0)
    assert rmse(quiet(mapper.transform, cap).values, test.truth.values) < 0.02


def test_trained_route_on_the_virtual_actor_beats_the_key_faces(rigs, takes, keys):
    tilly, _ = rigs
    train, test = takes[:3], takes[4]
    trained = quiet(CrossMapper(rig=tilly, route="trained").fit, [t.capture for t in train], [t.truth for t in train])
    K = len(trained.solved_)
    assert trained.whiten_.shape == (K, K) and trained.inv_sdw_.shape == (120, K)
    assert 0 < trained.cv_mse_ < 0.01 and trained.alpha_ > 0
    keyed = quiet(CrossMapper(rig=tilly, route="key-face").fit, *keys)
    e_trained = rmse(quiet(trained.transform, test.capture).values, test.truth.values)
    e_keys = rmse(quiet(keyed.transform, test.capture).values, test.truth.values)
    assert e_trained < 0.05 and e_trained < e_keys, (e_trained, e_keys)


# -- dense tracks ----------------------------------------------------------------------------
def test_dense_vertex_tracks_on_the_ict_rig(ict):
    rig, lower, _ = ict
    rng = np.random.default_rng(3)
    head = rng.choice(head_rigid_vertices(rig), 60, replace=False)  # the tracked head, for stabilizing
    tracks = np.concatenate([lower, head])
    W = drive_curves(rig.controls, 240, 60.0, rng)                    # the 27 jaw and mouth shapes
    driven = np.flatnonzero(W.max(axis=0) > 0)
    cap, _ = record(rig.evaluate(W)[:, tracks], [f"v{i}" for i in tracks], 60.0, rng, noise_mm=NOISE_MM)
    assert 0.08 < np.isnan(cap.points[..., 0]).mean() < 0.12
    with pytest.warns(UserWarning, match="stay at their lower bound: browDown_L.*eyeWide_R"):
        mapper = CrossMapper(rig=rig, smooth=0).fit(cap)
    assert mapper.face_ == "same" and mapper.method_ == "vertices"
    result = quiet(mapper.retarget, cap)
    e = result.curves.values - W
    assert rmse(e[:, driven], 0) <= 0.03
    assert np.abs(np.delete(e, driven, axis=1)).max() < 0.1       # undriven: unsolved at 0, or near 0
    assert np.sqrt(np.nanmean(result.residuals ** 2)) * 10 <= 1.5 * NOISE_MM * np.sqrt(3)


# -- the mapper file -------------------------------------------------------------------------
def test_mapper_file_round_trip_and_refusal(tmp_path, rigs, takes, keys):
    tilly, actor = rigs
    mapper = quiet(CrossMapper(rig=tilly, route="key-face", l1=0.01).fit, *keys)
    path = tmp_path / "m.npz"
    crossmap.save(mapper, path)
    with np.load(path, allow_pickle=False) as z:                   # no pickle anywhere
        meta = json.loads(str(z["meta"]))
    assert meta["kind"] == "mapper" and meta["route"] == "key-face" and meta["mapper_version"] == MAPPER_VERSION == 5
    assert meta["controls_"] == list(tilly.controls) and meta["labels_"] == list(mapper.labels_)
    assert meta["rig_fingerprint_"] == rig_fingerprint(tilly) and meta["params"]["l1"] == 0.01
    back = load_mapper(path, tilly)
    assert back.get_params()["l1"] == 0.01 and back.route == "key-face"
    a, b = quiet(mapper.transform, takes[0].capture), quiet(back.transform, takes[0].capture)
    np.testing.assert_array_equal(a.values, b.values)
    with pytest.raises(FormatError, match="m.npz: this mapper was fitted for a rig with controls"):
        load_mapper(path, grid_rig())
    with pytest.raises(FormatError, match="fitted for another rig .* same control names but other shapes"):
        load_mapper(path, actor)
    bare = crossmap.load(path)                                      # without a rig: refuses to transform
    with pytest.raises(CrossmapError, match="the mapper has no rig; set one"):
        bare.transform(takes[0].capture)
    # a version-1 file called the control names names_: still read
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
    old = {**{k: v for k, v in meta.items() if k != "controls_"}, "names_": meta["controls_"], "mapper_version": 1}
    np.savez(tmp_path / "v1.npz", meta=np.array(json.dumps(old)), **arrays)
    v1 = load_mapper(tmp_path / "v1.npz", tilly)
    np.testing.assert_array_equal(quiet(v1.transform, takes[0].capture).values, a.values)
    # a version-2 file has no control prior: read with the defaults, which add no rows to the solve
    params = {k: v for k, v in meta["params"].items() if k not in ("prior", "prior_weight", "antagonists")}
    v2 = {**{k: v for k, v in meta.items() if k != "tracker_"}, "params": params, "mapper_version": 2}
    np.savez(tmp_path / "v2.npz", meta=np.array(json.dumps(v2)), **arrays)
    back2 = load_mapper(tmp_path / "v2.npz", tilly)
    assert back2.prior == "auto" and not hasattr(back2, "prior_P_")
    # a version-3 file had the prior along every direction: read so
    v3 = {**meta, "params": {k: v for k, v in meta["params"].items() if k != "prior_relative"}, "mapper_version": 3}
    np.savez(tmp_path / "v3.npz", meta=np.array(json.dumps(v3)), **arrays)
    assert load_mapper(tmp_path / "v3.npz", tilly).prior_relative is None and back.prior_relative == 1.0
    # a version-4 file weighted the mouth's aperture and width as any coordinate: read so
    v4 = {**meta, "params": {k: v for k, v in meta["params"].items() if k != "mouth_weight"}, "mapper_version": 4}
    np.savez(tmp_path / "v4.npz", meta=np.array(json.dumps(v4)), **arrays)
    assert load_mapper(tmp_path / "v4.npz", tilly).mouth_weight == 0 and back.mouth_weight == 3.0
    np.testing.assert_array_equal(quiet(back2.transform, takes[0].capture).values, a.values)


def test_mouth_sites_are_the_lips_middle_and_the_corners():
    """The sites a solve with a prior reads the lip aperture and mouth width between, on each
    shipped face; none where the markers have no lip sites."""
    for name in ("tilly", "actor", "ict"):
        rig = crossmap.load(MESHES / name)
        sites, labels = rig.site_neutral(), rig.sites.labels
        assert [labels[i] for i in mouth_sites(sites, rig)] == ["ULip_C", "LLip_C", "Corner_L", "Corner_R"]
        head = [i for i, label in enumerate(labels) if label in HEAD_RIGID_MARKERS]
        assert mouth_sites(sites[head], rig) is None


def test_geometric_route_warns_of_missing_sites_once_and_leaks_no_numpy_warning(short_take):
    cap = crossmap.load(short_take)
    keep = [m for m, label in enumerate(cap.labels) if label not in ("Corner_L", "Corner_R", "LLip_C", "ULip_C")]
    lacking = Capture(cap.points[:, keep], [cap.labels[m] for m in keep], cap.fps, cap.units)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mapper = CrossMapper(rig=crossmap.load(MESHES / "tilly")).fit(lacking)
        mapper.retarget(lacking)
    messages = [str(w.message) for w in caught]
    missing = [m for m in messages if "missing from the capture" in m]
    assert len(missing) == 1 and missing[0].startswith("4 of the 40 marker sites the rig knows"), messages
    assert all(w.category is CorrespondenceWarning for w in caught), messages  # no "Mean of empty slice"
    assert not any("mapper does not know" in m for m in messages)
