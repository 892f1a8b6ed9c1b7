"""MediaPipe Face Mesh (.npz, .json) and OpenFace (.csv) landmark readers: bad files, round trips."""

import io
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import crossmap
from crossmap import Capture, Curves
from crossmap.errors import FormatError
from crossmap.io.mediapipe import FACE_WIDTH_CM, WIDTH_LANDMARKS, write_landmarks_json, write_landmarks_npz
from crossmap.io.openface import N_OPENFACE

from fixtures import face_capture, of_capture


def normalized(n_frames=5, n_landmarks=478, seed=0):
    rng = np.random.default_rng(seed)
    L = np.column_stack([rng.uniform(0.3, 0.7, n_landmarks), rng.uniform(0.3, 0.7, n_landmarks),
                         rng.uniform(-0.05, 0.05, n_landmarks)])
    return np.repeat(L[None], n_frames, axis=0)


def write_npz(path, **arrays):
    np.savez(path, **arrays)
    return path


# -- bad files first ------------------------------------------------------------------------------
def test_mediapipe_npz_wrong_landmark_count(tmp_path):
    path = write_npz(tmp_path / "clip.npz", landmarks=normalized()[:, :100], fps=25.0, size=[640, 480])
    with pytest.raises(FormatError, match=r"clip.npz.*468 or 478.*\(5, 100, 3\)"):
        crossmap.load(path)


def test_mediapipe_npz_missing_size(tmp_path):
    path = write_npz(tmp_path / "clip.npz", landmarks=normalized(), fps=25.0)
    with pytest.raises(FormatError, match=r"clip.npz.*lacks 'size'.*width, height"):
        crossmap.load(path)


def test_mediapipe_all_frames_failed(tmp_path):
    L = np.full((6, 478, 3), np.nan)
    path = write_npz(tmp_path / "clip.npz", landmarks=L, fps=25.0, size=[640, 480])
    with pytest.raises(FormatError, match=r"clip.npz.*lost the face in all 6 frames"):
        crossmap.load(path)
    with open(tmp_path / "clip.json", "w") as f:
        json.dump({"fps": 25, "size": [640, 480], "frames": [[], None, []]}, f)
    with pytest.raises(FormatError, match=r"clip.json.*lost the face in all 3 frames"):
        crossmap.load(tmp_path / "clip.json")


def test_mediapipe_json_bad_documents(tmp_path):
    frame = [{"x": 0.5, "y": 0.5, "z": 0.0}] * 478
    cases = {
        "size": ({"fps": 25, "frames": [frame]}, r"lacks 'size'"),
        "count": ({"fps": 25, "size": [640, 480], "frames": [frame[:60]]}, r"468 or 478"),
        "mixed": ({"fps": 25, "size": [640, 480], "frames": [frame, frame[:468]]}, r"different numbers"),
        "key": ({"fps": 25, "size": [640, 480], "frames": [[{"x": 0.5, "y": 0.5}] * 478]}, r"x, y and z"),
        "fps": ({"fps": -1, "size": [640, 480], "frames": [frame]}, r"fps must be a positive"),
        "width": ({"fps": 25, "size": [640], "frames": [frame]}, r"size must be"),
    }
    for name, (doc, message) in cases.items():
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(doc))
        with pytest.raises(FormatError, match=rf"{name}.json.*{message}"):
            crossmap.load(path)


def test_openface_bad_files(tmp_path):
    good = io.StringIO()
    crossmap.save(of_capture(), good, format="openface")
    lines = good.getvalue().splitlines()
    cases = {
        "fewer": (lines[0].replace(", X_67", "") + "\n", r"X_0..X_67.*lacks X_67"),
        "failed": ("\n".join([lines[0]] + [ln.replace(", 0.98, 1, ", ", 0, 0, ") for ln in lines[1:]]) + "\n",
                   r"lost the face in all 4 frames"),
        "faces": ("\n".join([lines[0], lines[1], lines[2].replace(", 0, ", ", 1, ", 1)]) + "\n", r"2 faces"),
        "short": ("\n".join([lines[0], lines[1][:40]]) + "\n", r"line 2 has fewer fields"),
        "empty": ("", r"the file is empty"),
    }
    for name, (text, message) in cases.items():
        path = tmp_path / f"{name}.csv"
        path.write_text(text)
        with pytest.raises(FormatError, match=rf"{name}.csv.*{message}"):
            crossmap.load(path, format="openface")


def test_writers_refuse_other_captures(tmp_path):
    markers = Capture(np.zeros((2, 3, 3)), ["a", "b", "c"], 25.0, "cm")
    with pytest.raises(crossmap.errors.CrossmapError, match="of0 ... of67"):
        crossmap.save(markers, tmp_path / "x.csv", format="openface")
    with pytest.raises(crossmap.errors.CrossmapError, match="mp0 ... mp467"):
        crossmap.save(markers, tmp_path / "x.npz", format="mediapipe-npz")


# -- recognized by content ------------------------------------------------------------------------
def test_content_decides_the_reader(tmp_path):
    L = normalized()
    with open(tmp_path / "mp.npz", "wb") as f:
        write_landmarks_npz(f, L, 25.0, (640, 480))
    with open(tmp_path / "mp.json", "w") as f:
        write_landmarks_json(f, L, 25.0, (640, 480))
    crossmap.save(of_capture(), tmp_path / "of.csv", format="openface")
    for name, prefix in (("mp.npz", "mp"), ("mp.json", "mp"), ("of.csv", "of")):
        cap = crossmap.load(tmp_path / name)
        assert isinstance(cap, Capture) and cap.labels[0] == f"{prefix}0" and cap.units == "cm"
    # crossmap's own files with the same suffixes still read as before
    curves = Curves(np.zeros((3, 2)), ["a", "b"], 25.0)
    for suffix in (".npz", ".csv", ".json"):
        crossmap.save(curves, tmp_path / f"c{suffix}")
        assert isinstance(crossmap.load(tmp_path / f"c{suffix}"), Curves)


def test_mediapipe_scale_and_axes(tmp_path):
    """The face's width is FACE_WIDTH_CM (or face_width); image y down becomes y up, MediaPipe's
    nearer-is-smaller z becomes z toward the camera."""
    L = normalized(n_frames=4)
    L[:, 10] = [0.5, 0.2, 0.0]      # high in the image
    L[:, 11] = [0.5, 0.5, -0.05]    # nearer the camera
    L[:, 12] = [0.5, 0.5, 0.0]
    with open(tmp_path / "mp.npz", "wb") as f:
        write_landmarks_npz(f, L, 30.0, (640, 480))
    cap = crossmap.load(tmp_path / "mp.npz")
    a, b = WIDTH_LANDMARKS
    assert np.linalg.norm(cap.points[:, a] - cap.points[:, b], axis=1) == pytest.approx(FACE_WIDTH_CM)
    assert cap.points[0, 10, 1] > cap.points[0, 12, 1] and cap.points[0, 11, 2] > cap.points[0, 12, 2]
    wide = crossmap.load(tmp_path / "mp.npz", face_width=15.0)
    assert np.allclose(wide.points, cap.points * 15.0 / FACE_WIDTH_CM)
    assert cap.fps == 30.0


def test_mediapipe_scale_follows_the_face_toward_the_camera(tmp_path):
    """A face that doubles in the image (it came nearer) keeps its size in cm."""
    cap = face_capture(lost=())
    L = crossmap.io.mediapipe.cm_to_landmarks(cap.points, (640, 480), cap.fps)
    grow = np.linspace(1.0, 1.6, len(L))[:, None, None]
    L[..., :2] = 0.5 + (L[..., :2] - 0.5) * grow
    L[..., 2] *= grow[..., 0]
    with open(tmp_path / "mp.npz", "wb") as f:
        write_landmarks_npz(f, L, cap.fps, (640, 480))
    back = crossmap.load(tmp_path / "mp.npz")
    a, b = WIDTH_LANDMARKS
    width = np.linalg.norm(back.points[:, a] - back.points[:, b], axis=1)
    assert np.ptp(width) < 0.02 * FACE_WIDTH_CM


# -- round trips ----------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt,suffix", [("mediapipe-npz", ".npz"), ("mediapipe-json", ".json")])
@pytest.mark.parametrize("n_landmarks", [468, 478])
def test_mediapipe_round_trip(tmp_path, fmt, suffix, n_landmarks):
    cap = face_capture(n_landmarks)
    path = tmp_path / f"clip{suffix}"
    crossmap.save(cap, path, format=fmt, size=(1280, 720))
    back = crossmap.load(path)
    assert back.labels == cap.labels and back.fps == cap.fps and back.units == "cm"
    assert np.isnan(back.points[3]).all() and np.isfinite(np.delete(back.points, 3, axis=0)).all()
    assert np.allclose(back.points, cap.points, atol=1e-9, equal_nan=True)


def test_openface_round_trip_and_gaps(tmp_path):
    cap = of_capture()
    crossmap.save(cap, tmp_path / "of.csv", format="openface")
    back = crossmap.load(tmp_path / "of.csv")
    assert back.labels == cap.labels and back.fps == 30.0
    assert np.allclose(back.points, cap.points, atol=1e-12, equal_nan=True)
    row = (tmp_path / "of.csv").read_text().splitlines()[3].split(", ")
    assert row[4] == "0"      # the lost frame is written as OpenFace writes it: success 0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=3 * N_OPENFACE, max_size=3 * N_OPENFACE),
       st.floats(1.0, 240.0))
def test_openface_round_trip_property(values, fps):
    X = np.asarray(values).reshape(1, N_OPENFACE, 3)
    cap = Capture(np.concatenate([X, X + 1.0]), [f"of{j}" for j in range(N_OPENFACE)], fps, "cm")
    out = io.StringIO()
    crossmap.save(cap, out, format="openface")
    with tempfile.TemporaryDirectory() as folder:     # hypothesis runs the body many times per fixture
        path = Path(folder) / "of.csv"
        path.write_text(out.getvalue())
        back = crossmap.load(path, fps=fps)
    assert np.allclose(back.points, cap.points, rtol=1e-12, atol=1e-12)


def test_openface_real_layout(tmp_path):
    """A FeatureExtraction file: leading spaces in the header, gaze, 2-D x_/y_ landmarks beside the
    3-D X_/Y_/Z_ ones, pose and action units; success 0 rows; the timestamp gives the rate."""
    rng = np.random.default_rng(3)
    n = 5
    cols = (["frame", "face_id", "timestamp", "confidence", "success", "gaze_0_x", "gaze_angle_x"]
            + [f"x_{i}" for i in range(68)] + [f"y_{i}" for i in range(68)]
            + [f"X_{i}" for i in range(68)] + [f"Y_{i}" for i in range(68)] + [f"Z_{i}" for i in range(68)]
            + ["pose_Tx", "pose_Rx", "AU01_r", "AU45_c"])
    xyz = rng.normal(size=(n, 3, 68)) * 30 + np.array([0, 0, 500.0])[None, :, None]
    lines = [", ".join(cols)]
    for f in range(n):
        ok = f != 1
        vals = [f + 1, 0, f / 29.97, 0.97 if ok else 0.0, int(ok), 0.1, 0.2]
        vals += list(rng.uniform(0, 640, 136)) + list(xyz[f].reshape(-1)) + [1.0, 0.1, 0.5, 0]
        lines.append(", ".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in vals))
    (tmp_path / "webcam.csv").write_text("\n".join(lines) + "\n")
    cap = crossmap.load(tmp_path / "webcam.csv")
    assert cap.fps == pytest.approx(29.97, abs=1e-3) and cap.n_markers == 68
    assert np.isnan(cap.points[1]).all()
    expected = np.array([xyz[0, 0, 5], -xyz[0, 1, 5], -xyz[0, 2, 5]]) / 10.0
    assert np.allclose(cap.points[0, 5], expected, rtol=1e-5)


def test_capture_info_describes_trackers(tmp_path, capsys):
    from crossmap.cli import main

    cap = face_capture()
    crossmap.save(cap, tmp_path / "clip.npz", format="mediapipe-npz")
    assert main(["capture", "info", str(tmp_path / "clip.npz"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["tracker"] == "MediaPipe Face Mesh" and info["n_markers"] == 478
    assert info["frames_lost"] == 1 and info["units"] == "cm"
