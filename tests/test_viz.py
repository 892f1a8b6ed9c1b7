import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from crossmap import Capture, Curves
from crossmap.errors import CrossmapError
from crossmap.viz import animate, render_shape_grid

from fixtures import grid_rig


def test_shape_grid_renders_every_panel(tmp_path):
    rig = grid_rig(n_shapes=3)
    path = render_shape_grid(rig, tmp_path / "grid.png", cols=2, panel=(120, 100))
    img = np.asarray(Image.open(path).convert("RGB")).astype(float)
    assert img.shape == (2 * 100, 2 * 120, 3)
    for r in range(2):
        for c in range(2):
            tile = img[r * 100:(r + 1) * 100, c * 120:(c + 1) * 120]
            assert tile.std() > 5, f"panel {r},{c} is blank"


# -- animate --------------------------------------------------------------------------------
def _ramp(n=12, fps=24.0):
    """shape0 rises over the first half, then holds: frames after the ramp show the same pose."""
    w = np.zeros((n, 2))
    w[:, 0] = 4.0 * np.minimum(np.arange(n) / (n // 2), 1.0)
    return Curves(w, ["shape0", "shape2"], fps)


def _mp4_frames(path):
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    return meta, np.stack([np.frombuffer(b, np.uint8).reshape(height, width, 3) for b in reader])


def test_animate_bad_input_writes_nothing(tmp_path):
    rig = grid_rig(3)
    with pytest.raises(CrossmapError, match="animate writes .mp4 or .gif, not '.avi'"):
        animate(rig, _ramp(), tmp_path / "m.avi")
    with pytest.raises(CrossmapError, match="curves name controls the rig lacks: jawOpen"):
        animate(rig, Curves(np.zeros((3, 1)), ["jawOpen"], 24), tmp_path / "m.mp4")
    with pytest.raises(CrossmapError, match="animate: the curves are empty"):
        animate(rig, Curves(np.zeros((0, 1)), ["shape0"], 24), tmp_path / "m.mp4")
    with pytest.raises(CrossmapError, match="needs an even width and height"):
        animate(rig, _ramp(), tmp_path / "m.mp4", size=(161, 120))
    with pytest.raises(CrossmapError, match="size must be .width, height."):
        animate(rig, _ramp(), tmp_path / "m.gif", size=(8, 8))
    with pytest.raises(CrossmapError, match="captured must be .n_frames=12, n_markers, 3."):
        animate(rig, _ramp(), tmp_path / "m.mp4", captured=np.zeros((5, 2, 3)))
    with pytest.raises(CrossmapError, match="captured is at 60 fps but the curves are at 24 fps"):
        animate(rig, _ramp(), tmp_path / "m.mp4", captured=Capture(np.zeros((12, 2, 3)), ["a", "b"], 60))
    assert not any(tmp_path.iterdir())


def test_animate_mp4_frames_follow_the_mouth(tmp_path):
    rig = grid_rig(3)
    out = animate(rig, _ramp(), tmp_path / "m.mp4", size=(160, 120))
    meta, frames = _mp4_frames(out)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert frames.shape == (12, 120, 160, 3)
    body = frames[:, 40:].astype(float)  # below the time label
    moving = np.abs(body[1:6] - body[:5]).mean(axis=(1, 2, 3))
    holding = np.abs(body[7:] - body[6:-1]).mean(axis=(1, 2, 3))
    assert moving.min() > 10 * max(holding.max(), 0.05), (moving, holding)
    assert [p.name for p in tmp_path.iterdir()] == ["m.mp4"]


def test_animate_gif_resamples_and_draws_the_markers(tmp_path):
    rig = grid_rig(3)
    curves = _ramp(n=12, fps=24.0)
    sites = rig.site_positions(rig.weights(shape0=0.0))  # (n_sites, 3)
    X = np.repeat(sites[None], 12, axis=0)
    X[3:, 1] = np.nan  # a gap
    plain = animate(rig, curves, tmp_path / "plain.gif", fps=12, size=(160, 120))
    marked = animate(rig, curves, tmp_path / "marked.gif", fps=12, size=(160, 120), captured=X)
    a, b = iio.imread(plain, index=None), iio.imread(marked, index=None)
    assert a.shape[:3] == b.shape[:3] == (6, 120, 160)
    assert iio.immeta(plain)["duration"] == pytest.approx(1000 / 12, abs=10)
    assert np.abs(a[0].astype(float) - b[0]).mean() > 0.2  # markers beside the face
