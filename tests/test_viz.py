import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from crossmap import Capture, Curves
from crossmap.errors import CrossmapError, FileAccessError, FormatError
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
    V = rig.V.copy()
    out = animate(rig, _ramp(), tmp_path / "m.mp4", size=(160, 120))
    np.testing.assert_array_equal(rig.V, V)   # the rig is not left posed at the last frame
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


# -- sound ------------------------------------------------------------------------------------
def _recording(path, seconds=2.0, rate=16000):
    """Tone bursts of rising loudness (a recognisable envelope), written as 16-bit WAV."""
    import soundfile

    t = np.arange(int(seconds * rate)) / rate
    bursts = (np.sin(2 * np.pi * 3.0 * t) > 0.3) * (0.2 + 0.6 * t / seconds)
    soundfile.write(path, (bursts * np.sin(2 * np.pi * 440 * t)).astype(np.float32), rate, subtype="PCM_16")
    return path


def _envelope(x, n=160):
    m = len(x) // n
    return np.sqrt((np.asarray(x[:m * n]).reshape(m, n) ** 2).mean(axis=1))


def test_sound_bad_input_writes_nothing(tmp_path):
    rig = grid_rig(3)
    wav = _recording(tmp_path / "a.wav")
    (tmp_path / "notes.wav").write_text("not a recording")
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(CrossmapError, match="a .gif movie has no sound; write an .mp4"):
        animate(rig, _ramp(), out / "m.gif", audio=wav)
    with pytest.raises(FileAccessError, match="missing.wav"):
        animate(rig, _ramp(), out / "m.mp4", audio=tmp_path / "missing.wav")
    with pytest.raises(FormatError, match="notes.wav: not a sound file libsndfile reads"):
        animate(rig, _ramp(), out / "m.mp4", audio=tmp_path / "notes.wav")
    with pytest.raises(CrossmapError, match="offset is the recording's time at the first frame: it needs audio="):
        animate(rig, _ramp(), out / "m.mp4", offset=1.0)
    with pytest.raises(CrossmapError, match="offset 5 s puts the 0.5 s movie outside the recording"):
        animate(rig, _ramp(), out / "m.mp4", audio=wav, offset=5.0)
    assert not any(out.iterdir())


def test_the_movie_carries_the_recording_in_sync(tmp_path):
    import soundfile

    from crossmap.viz.soundtrack import decode_audio, movie_streams

    rig = grid_rig(3)
    wav = _recording(tmp_path / "voice.wav")
    curves = Curves(_ramp(n=24, fps=24.0).values, ["shape0", "shape2"], 24.0, start=0.5)
    out = animate(rig, curves, tmp_path / "m.mp4", size=(160, 120), audio=wav)   # offset: the curves' start
    video, audio = movie_streams(out)
    assert (video.kind, video.codec, audio.kind, audio.codec) == ("video", "h264", "audio", "aac")
    assert video.duration == pytest.approx(1.0) and abs(audio.duration - video.duration) <= 1 / 24
    source, rate = soundfile.read(wav, dtype="float32")
    heard = _envelope(decode_audio(out, rate))
    played = _envelope(source[int(0.5 * rate):int(1.5 * rate)])
    later = _envelope(source[int(0.8 * rate):int(1.8 * rate)])
    assert np.corrcoef(heard, played)[0, 1] >= 0.9 > np.corrcoef(heard, later)[0, 1]
    # an explicit offset; the recording's end is padded with silence so both streams end together
    out = animate(rig, curves, tmp_path / "late.mp4", size=(160, 120), audio=wav, offset=1.5)
    video, audio = movie_streams(out)
    assert abs(audio.duration - video.duration) <= 1 / 24
    tail = decode_audio(out, rate)
    assert np.abs(tail[int(0.6 * rate):]).max() < 0.01 < np.abs(tail[:int(0.4 * rate)]).max()


def test_a_silent_movie_has_one_stream(tmp_path):
    from crossmap.viz.soundtrack import movie_streams

    out = animate(grid_rig(3), _ramp(), tmp_path / "m.mp4", size=(160, 120))
    assert [s.kind for s in movie_streams(out)] == ["video"]


# -- lights, materials, captions ----------------------------------------------------------------
def test_three_lights_light_the_lower_face_and_the_mouth_socket_is_dark(tmp_path):
    from crossmap.characters import load_character
    from crossmap.viz.scene import KIT

    tilly = load_character("tilly")
    out = animate(tilly, Curves(np.array([[1.0], [1.0]]), ["jawOpen"], 24.0), tmp_path / "open.mp4", size=(320, 240))
    _, frames = _mp4_frames(out)
    img = frames[0].astype(float)
    background = img.min(axis=2) > 235
    socket = ~background & (img[:, :, 0] > 1.6 * img[:, :, 1])     # dark red: SOCKET, however lit
    skin = ~background & ~socket
    rows = np.flatnonzero(~background.all(axis=1))
    top, height = rows[0], rows[-1] - rows[0]

    def lit(a, b):
        band = slice(top + int(a * height), top + int(b * height))
        return float(img[band][skin[band]].mean())

    # VTK's default lights leave the jaw and chin at 0.66 of the forehead's brightness
    assert lit(0.5, 0.8) >= 0.85 * lit(0.0, 0.3), (lit(0.5, 0.8), lit(0.0, 0.3))
    assert socket.sum() > 300 and len(KIT) == 3


def test_a_caption_is_fitted_to_its_panel():
    from crossmap.viz.scene import add_caption, _drawn_size
    from crossmap.viz.render import _pyvista

    pv = _pyvista()
    plotter = pv.Plotter(off_screen=True, window_size=(200, 150))
    try:
        short = add_caption(plotter, "jawOpen", (200, 150))
        long = add_caption(plotter, "captured (actor): 40 points, RMS 0.42 mm; blue: fit", (200, 150))
        assert short.GetTextProperty().GetFontSize() == 18 and "\n" not in short.GetInput()
        width, height = _drawn_size(long, plotter.renderer, long.GetInput())
        assert width <= 200 - 16 and long.GetPosition()[1] + height <= 150 - 8 + 1e-9
        assert "\n" in long.GetInput() and long.GetInput().replace("\n", " ") == \
            "captured (actor): 40 points, RMS 0.42 mm; blue: fit"   # broken between clauses, nothing lost
    finally:
        plotter.close()
