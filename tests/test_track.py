"""``crossmap track``: a rendered video with sound through MediaPipe (skipped without the tool
environment, ``make mediapipe``) and its audio out for ``dam align``."""

import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

import crossmap
from crossmap.cli import main
from crossmap.track import tool_python

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / ".tools" / "mediapipe-venv" / "bin" / "python"


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """Twelve frames of the actor opening its jaw (pyvista, off screen) with a tone, as MP4."""
    import subprocess

    import imageio.v3 as iio
    import imageio_ffmpeg

    sys.path.insert(0, str(ROOT / "tools"))
    from face_camera import face_camera, plotter, render

    from crossmap.characters import load_character

    folder = tmp_path_factory.mktemp("video")
    rig = load_character("actor")
    camera = face_camera(rig, size=(480, 480))
    p, mesh = plotter(rig, camera)
    frames = [render(p, mesh, rig.evaluate(rig.weights(jawOpen=a)))[0] for a in np.linspace(0, 0.6, 12)]
    p.close()
    iio.imwrite(folder / "silent.mp4", np.stack(frames), fps=12, codec="libx264")
    sf.write(folder / "tone.wav", 0.2 * np.sin(2 * np.pi * 220 * np.arange(16000) / 16000), 16000)
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-y", "-i", str(folder / "silent.mp4"),
                    "-i", str(folder / "tone.wav"), "-c:v", "copy", "-c:a", "aac", "-shortest",
                    str(folder / "clip.mp4")], check=True)
    return folder


def test_track_needs_the_tool_environment(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("CROSSMAP_MEDIAPIPE_PYTHON", raising=False)
    with pytest.raises(crossmap.errors.CrossmapError, match="make mediapipe"):
        tool_python(tmp_path / "nothing")
    (tmp_path / "v.mp4").write_bytes(b"")
    assert main(["track", str(tmp_path / "v.mp4"), "--out", str(tmp_path / "c.npz"),
                 "--python", str(tmp_path / "nothing")]) == 2
    assert "make mediapipe" in capsys.readouterr().err
    assert main(["track", str(tmp_path / "missing.mp4"), "--out", str(tmp_path / "c.npz")]) == 2


@pytest.mark.slow
@pytest.mark.skipif(not TOOL.is_file(), reason="no MediaPipe tool environment (make mediapipe)")
def test_track_a_rendered_video(video, tmp_path):
    out, wav = tmp_path / "clip.npz", tmp_path / "clip.wav"
    assert main(["track", str(video / "clip.mp4"), "--out", str(out), "--audio", str(wav), "--python", str(TOOL)]) == 0
    cap = crossmap.load(out)
    assert cap.n_markers == 478 and cap.fps == pytest.approx(12.0) and cap.n_frames == 12
    assert np.isfinite(cap.points).all()
    # the jaw opens: the lips' outer centres part
    gap = np.linalg.norm(cap.points[:, 0] - cap.points[:, 17], axis=1)
    assert gap[-1] > gap[0] + 0.3
    audio, rate = sf.read(wav)
    assert rate == 16000 and audio.ndim == 1 and 0.9 < len(audio) / rate < 1.1


def test_audio_of_a_silent_video_is_one_clear_error(tmp_path):
    import imageio.v3 as iio

    from crossmap.track import extract_audio

    iio.imwrite(tmp_path / "silent.mp4", np.zeros((4, 64, 64, 3), np.uint8), fps=4, codec="libx264")
    with pytest.raises(crossmap.errors.FormatError, match="silent.mp4.*cannot extract its audio"):
        extract_audio(tmp_path / "silent.mp4", tmp_path / "a.wav")
    assert not (tmp_path / "a.wav").exists()
