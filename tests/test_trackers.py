"""Video-tracker landmarks on rigs (crossmap.markers.trackers) and their retargeting against the virtual
actor's ground truth, with and without the control prior (crossmap.solve.prior)."""

import json
import warnings

import numpy as np
import pytest

import crossmap
from crossmap import Capture
from crossmap.characters import HEAD_RIGID_MARKERS, MARKER_SET, load_character
from crossmap.core.rig import Rig
from crossmap.errors import CrossmapError
from crossmap.io.mediapipe import SCALE_LANDMARKS, write_landmarks_npz
from crossmap.mapper import CrossMapper
from crossmap.markers.trackers import landmark_rig, rest_frame, tables, tracker_of
from crossmap.solve.prior import ANTAGONISTS, ControlPrior, fit_prior

@pytest.fixture(scope="module")
def rigs():
    return load_character("actor"), load_character("tilly")


@pytest.fixture(scope="module")
def take(rigs):
    from dam.actor.takes import generate_takes

    actor, tilly = rigs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return next(t for t, _ in generate_takes(1, 0, tilly, actor, fps=25.0))


def mediapipe_capture(tmp_path, rig, character, w, seed=0):
    from dam.actor.landmarks import film, landmark_points, to_mediapipe

    uvz, centre = film(landmark_points(rig, character, w), 25.0, np.random.default_rng(seed))
    path = tmp_path / f"{character}{seed}.npz"
    with open(path, "wb") as f:
        write_landmarks_npz(f, to_mediapipe(uvz, centre), 25.0, (640, 480))
    return crossmap.load(path)


def quiet_transform(mapper, capture):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mapper.transform(capture).values


def rmse(curves, truth):
    return float(np.sqrt(((curves.values - truth.values) ** 2).mean()))


def mouth_of(rig, W):
    """(n,) lip aperture and mouth width (between the corners) of ``rig`` at ``W``."""
    corners = rig.region_positions("mouth_corners", W)
    return rig.lip_aperture(W), np.linalg.norm(corners[:, 0] - corners[:, 1], axis=1)


def pairs_above(curves, level):
    """Frames with some antagonistic pair both above ``level``."""
    ix = {n: k for k, n in enumerate(curves.controls)}
    W = curves.values
    return int(np.any([(W[:, ix[a]] > level) & (W[:, ix[b]] > level) for a, b in ANTAGONISTS
                       if a in ix and b in ix], axis=0).sum())


# -- the tables -----------------------------------------------------------------------------------
def test_tracker_of():
    assert tracker_of(["mp0", "mp477"]) == "mediapipe" and tracker_of(["of0", "of67"]) == "openface"
    assert tracker_of(["mp0", "ULip_C"]) is None and tracker_of([]) is None


def test_tables_name_real_sites_and_landmarks():
    sites = set(MARKER_SET) | set(HEAD_RIGID_MARKERS)
    for tracker, n in (("mediapipe", 478), ("openface", 68)):
        t = tables()[tracker]
        assert set(t["sites"].values()) <= sites
        assert len(set(t["sites"].values())) == len(t["sites"])            # one landmark per site
        assert all(v.startswith("lm") and 0 <= int(v[2:]) < 68 for v in t["ibug68"].values())
        prefix = "mp" if tracker == "mediapipe" else "of"
        for key in ("sites", "ibug68", "rigid"):
            assert all(m.startswith(prefix) and 0 <= int(m[2:]) < n for m in t[key])
    # the MediaPipe reader's per-frame scale rests on the same rigid landmarks
    assert [f"mp{m}" for m in SCALE_LANDMARKS] == tables()["mediapipe"]["rigid"]
    # the jaw line is never head-rigid; the mouth corners are the well-known 61 / 291
    assert tables()["mediapipe"]["sites"]["mp61"] == "Corner_R" and tables()["mediapipe"]["sites"]["mp291"] == "Corner_L"


def test_rest_frame_is_a_still_closed_mouth(tmp_path, rigs, take):
    _, tilly = rigs
    cap = mediapipe_capture(tmp_path, tilly, "tilly", take.truth.values)
    f = rest_frame(cap)
    assert take.truth.values[f].max() < 0.1       # silence, not a bilabial held for a moment


def test_rest_frames_see_through_tracker_jitter(tmp_path, rigs):
    """Jitter of 1.5 px (about 2 mm at the face, MediaPipe's on rendered faces) makes some held
    bilabial look stiller than silence frame by frame; the smoothed shape finds the silence. The
    unsmoothed rule found it in 8 of these 12 tracks, the smoothed one in 10."""
    from dam.actor.landmarks import Jitter, film, landmark_points, to_mediapipe
    from dam.actor.takes import generate_takes
    from crossmap.markers.trackers import rest_frames

    actor, tilly = rigs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        takes = [t for t, _ in generate_takes(3, 0, tilly, actor, fps=25.0)]
    at_rest = 0
    for k, take in enumerate(takes):
        P = landmark_points(actor, "actor", take.actor.values)
        for seed in range(4):
            uvz, centre = film(P, 25.0, np.random.default_rng(seed), jitter=Jitter(white_px=1.5, drift_px=0.4))
            with open(tmp_path / "j.npz", "wb") as f:
                write_landmarks_npz(f, to_mediapipe(uvz, centre), 25.0, (640, 480))
            cap = crossmap.load(tmp_path / "j.npz")
            frames = rest_frames(cap)    # the rest frame, then the rest of its 0.4 s where the face was found
            assert frames[0] == rest_frame(cap) and len(set(frames)) == len(frames) and 5 <= len(frames) <= 10
            assert np.ptp(frames) < 10 and np.isfinite(cap.points[frames, 0, 0]).all()
            at_rest += take.actor.values[frames[0]].max() < 0.1
    assert at_rest >= 10


# -- landmarks meet rigs --------------------------------------------------------------------------
def test_landmark_rig_routes(tmp_path, rigs, take):
    actor, tilly = rigs
    cap = mediapipe_capture(tmp_path, actor, "actor", take.actor.values)
    f = rest_frame(cap)
    setup = landmark_rig(tilly, cap, neutral=f)
    assert setup.route == "sites" and len(setup.head) >= 10
    assert set(setup.head) <= set(tables()["mediapipe"]["rigid"])
    assert np.array_equal(setup.rig.B, tilly.B) and setup.rig.sites.labels == setup.labels
    bare = Rig(tilly.V, tilly.F, tilly.B, tilly.controls, ranges=tilly.ranges, regions=tilly.regions, units=tilly.units)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        closest = landmark_rig(bare, cap, neutral=f)
    assert closest.route == "closest" and len(closest.labels) > len(setup.labels)
    blind = Capture(np.where(np.isin(np.arange(cap.n_markers), [cap.index(m) for m in setup.head])[None, :, None],
                             np.nan, cap.points), cap.labels, cap.fps, cap.units)
    with pytest.raises(CrossmapError, match="head-rigid landmarks"):
        landmark_rig(tilly, blind, neutral=f)


def test_ict_rig_takes_the_ibug_table(tmp_path, rigs, take, ict):
    actor, _ = rigs
    ict = ict[0]
    cap = mediapipe_capture(tmp_path, actor, "actor", take.actor.values)
    setup = landmark_rig(ict, cap, neutral=rest_frame(cap))
    assert setup.route == "ibug68" and len(setup.labels) >= 40


# -- ground truth ---------------------------------------------------------------------------------
def test_prior_recovers_the_truth_from_video_landmarks(tmp_path, rigs, take):
    """Actor != character: the actor's face filmed and tracked (projected, jitter, lost frames, head
    motion, 25 fps), retargeted onto tilly; the prior (on by default) at least 30% below no prior."""
    actor, tilly = rigs
    cap = mediapipe_capture(tmp_path, actor, "actor", take.actor.values)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with_prior = CrossMapper(rig=tilly).fit(cap)
        without = CrossMapper(rig=tilly, prior="off").fit(cap)
        e_prior, e_none = rmse(with_prior.transform(cap), take.truth), rmse(without.transform(cap), take.truth)
        apart = CrossMapper(rig=tilly, prior="off", antagonists=1.0).fit(cap)
        both = {m: pairs_above(m.transform(cap), 0.4) for m in (without, apart)}
    assert hasattr(apart, "antagonist_R_") and both[apart] < both[without]
    assert hasattr(with_prior, "prior_P_") and not hasattr(without, "prior_P_")
    assert not hasattr(with_prior, "antagonist_R_")
    assert with_prior.face_ == "other" and with_prior.tracker_ == "mediapipe"
    assert e_prior <= 0.7 * e_none and e_prior < 0.2
    # the prior acts where the landmarks see less than it, and the lip aperture and mouth width the
    # landmarks measure weigh more: the lips' motion stays the solve's
    assert with_prior.prior_relative == 1.0 and with_prior.mouth_weight == 3.0
    assert [with_prior.labels_[i] for i in with_prior.mouth_sites_] == ["mp0", "mp15", "mp291", "mp61"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        unweighted = CrossMapper(rig=tilly, mouth_weight=0.0).fit(cap)
    assert not hasattr(unweighted, "mouth_sites_")
    truth_mouth = mouth_of(tilly, take.truth.values)
    kept = {m: [np.corrcoef(mouth_of(tilly, quiet_transform(m, cap))[i], truth_mouth[i])[0, 1] for i in range(2)]
            for m in (with_prior, without, unweighted)}
    for i in range(2):    # aperture, width
        assert kept[with_prior][i] >= kept[without][i] - 0.03
    assert kept[with_prior][1] > kept[unweighted][1]


def test_openface_track_retargets(tmp_path, rigs, take):
    from dam.actor.landmarks import film, ibug_from_mediapipe, landmark_points, to_openface

    actor, tilly = rigs
    P = landmark_points(actor, "actor", take.actor.values)[:, ibug_from_mediapipe()]
    uvz, _ = film(P, 25.0, np.random.default_rng(1))
    crossmap.save(to_openface(uvz, 25.0), tmp_path / "webcam.csv", format="openface")
    cap = crossmap.load(tmp_path / "webcam.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mapper = CrossMapper(rig=tilly).fit(cap)
        curves = mapper.transform(cap)
    assert mapper.tracker_ == "openface" and np.isfinite(curves.values).all()
    assert rmse(curves, take.truth) < 0.25


def test_mapper_file_keeps_a_custom_prior(tmp_path, rigs, take):
    actor, tilly = rigs
    cap = mediapipe_capture(tmp_path, actor, "actor", take.actor.values)
    prior = fit_prior([take.truth])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mapper = CrossMapper(rig=tilly, prior=prior, smooth=0).fit(cap)
        crossmap.save(mapper, tmp_path / "m.npz")
        back = crossmap.mapper.load_mapper(tmp_path / "m.npz", tilly)
        assert np.allclose(back.transform(cap).values, mapper.transform(cap).values)
    np.testing.assert_array_equal(back.mouth_sites_, mapper.mouth_sites_)   # the mouth's sites kept too
    assert isinstance(back.prior, ControlPrior) and back.prior.controls == prior.controls


def test_cli_retarget_landmarks(tmp_path, rigs, take, capsys):
    from crossmap.cli import main

    actor, _ = rigs
    mediapipe_capture(tmp_path, actor, "actor", take.actor.values)
    clip = tmp_path / "actor0.npz"
    crossmap.save(take.truth, tmp_path / "mine.csv")
    for extra in ([], ["--prior", str(tmp_path / "mine.csv"), "--face-width", "14"]):
        assert main(["retarget", str(clip), "--rig", "meshes/tilly", "--out", str(tmp_path / "out.csv"),
                     "--quiet", "--json"] + extra) == 0
        assert json.loads(capsys.readouterr().out)["n_frames"] == take.truth.n_frames
    with pytest.raises(SystemExit) as e:
        main(["retarget", str(clip), "--rig", "meshes/tilly", "--out", "x.csv", "--prior", "a.csv", "--no-prior"])
    assert e.value.code == 2
    c3d = tmp_path / "m.c3d"
    crossmap.save(Capture(np.zeros((2, 3, 3)), ["a", "b", "c"], 25.0, "mm"), c3d)
    assert main(["retarget", str(c3d), "--rig", "meshes/tilly", "--out", str(tmp_path / "o.csv"),
                 "--face-width", "14"]) == 2
    assert "face_width" in capsys.readouterr().err
