"""Movies of takes: the character posed frame by frame (and the captured markers), off screen, with
the recording's sound.

:func:`animate` writes H.264 ``.mp4`` (yuv420p, which browsers play; a recording's sound muxed as
AAC by :mod:`crossmap.viz.soundtrack`) or ``.gif`` through imageio-ffmpeg's bundled ffmpeg. Lights,
the skin and mouth-socket colours and the captions are :mod:`crossmap.viz.scene`'s.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.core.rig import Rig
from crossmap.errors import CrossmapError
from crossmap.io.atomic import atomic_file, scratch_file
from crossmap.progress import track
from crossmap.validation import check_curves_not_empty, check_fps, convert_units
from crossmap.viz.render import _pyvista, polydata
from crossmap.viz.scene import add_caption, add_face, light_kit
from crossmap.viz.soundtrack import mux_audio, read_recording

__all__ = ["animate", "MOVIE_SUFFIXES"]

#: what :func:`animate` writes
MOVIE_SUFFIXES = (".mp4", ".gif")


def _movie_size(size, suffix: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in size)
        ok = (width, height) == tuple(size) and width >= 16 and height >= 16
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CrossmapError(f"size must be (width, height) in whole pixels >= 16, got {size!r}")
    if suffix == ".mp4" and (width % 2 or height % 2):
        raise CrossmapError(f"size {width}x{height}: an .mp4 (H.264, yuv420p) needs an even width and height")
    return width, height


def _captured_points(captured, curves: Curves, rig: Rig, beside: bool) -> np.ndarray:
    """The markers as ``X (n_frames, n_markers, 3)`` in the rig's units, placed as ``beside`` says."""
    if isinstance(captured, Capture):
        if abs(captured.fps - curves.fps) > 1e-6 * curves.fps:
            raise CrossmapError(f"captured is at {captured.fps:g} fps but the curves are at {curves.fps:g} fps")
        X = convert_units(captured.points, captured.units, rig.units)
    else:
        X = np.array(captured, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3 or X.shape[0] != curves.n_frames:
        raise CrossmapError(f"captured must be (n_frames={curves.n_frames}, n_markers, 3) or a Capture of "
                            f"{curves.n_frames} frames; got {X.shape}")
    if not np.isfinite(X).any():
        raise CrossmapError("captured has no finite marker position")
    if beside:
        # the markers' centre one head-width to the character's left (screen right from the front)
        centre = rig.V.mean(axis=0) + [1.15 * np.ptp(rig.V[:, 0]), 0.0, 0.0]
        X = X - np.nanmean(X.reshape(-1, 3), axis=0) + centre
    return X


def _movie_writer(path: str, suffix: str, size: tuple[int, int], fps: float):
    import imageio_ffmpeg

    if suffix == ".mp4":
        options = dict(codec="libx264", pix_fmt_out="yuv420p", quality=8, output_params=["-movflags", "+faststart"])
    else:  # one palette for the whole movie, made by ffmpeg from the frames themselves
        options = dict(codec="gif", pix_fmt_out="pal8", output_params=[
            "-filter_complex", "split[a][b];[a]palettegen=stats_mode=diff[p];[b][p]paletteuse", "-loop", "0"])
    writer = imageio_ffmpeg.write_frames(path, size, fps=fps, macro_block_size=1, ffmpeg_log_level="error",
                                         **options)
    writer.send(None)  # start ffmpeg
    return writer


def animate(rig: Rig, curves: Curves, out: str | Path, *, captured=None, beside: bool = True,
            fps: float | None = None, size: tuple[int, int] = (640, 480), title: str = "", zoom: float = 1.3,
            audio=None, offset: float | None = None, progress: bool = False) -> Path:
    """Render the character posed by ``curves`` (and the captured markers) as a movie, with sound.

    One off-screen plotter renders every frame: only the mesh's points (and the markers') change,
    the scene, lights and camera stay, so frames are cheap and the view does not jump.

    Parameters
    ----------
    rig : Rig
    curves : Curves
        Names must be controls of ``rig`` (the others stay at 0).
    out : path
        ``.mp4`` (H.264, yuv420p, faststart: plays in browsers) or ``.gif``; written atomically.
    captured : (n_frames, n_markers, 3) array, or Capture, optional
        Markers to draw as spheres, frame for frame with ``curves`` (NaN = a gap, not drawn).
        An array is in the rig's units; a Capture is converted from its units and must have the
        curves' frame rate (turn a z-up capture with ``Capture.to_y_up`` first).
    beside : bool
        Move the markers (as a whole, the same offset every frame) to stand one head-width to the
        character's side; False draws them where they are, for markers already in the rig's space.
    fps : float, optional
        The movie's frame rate; by default the curves' (their frames one for one). Another rate
        resamples: weights linearly, markers from the nearest frame.
    size : (width, height)
        Pixels; even for ``.mp4``.
    title : str
        Shown top left, above the running time.
    zoom : float
        Camera zoom over the framing of the whole take.
    audio : path, optional
        A recording (WAV, FLAC, OGG) to play with the movie (``.mp4`` only): muxed as AAC, cut to
        the movie's length (silence where the recording does not reach).
    offset : float, optional
        With ``audio``: the second of the recording that plays with the first frame; default the
        curves' ``start`` (curves synthesized from the recording are on its clock).
    progress : bool
        A progress bar over the frames.

    Returns
    -------
    Path of the written movie.
    """
    w = rig.weights_from(curves)
    check_curves_not_empty(curves, "animate")
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in MOVIE_SUFFIXES:
        raise CrossmapError(f"{out}: animate writes {' or '.join(MOVIE_SUFFIXES)}, not {suffix or 'no suffix'!r}")
    size = _movie_size(size, suffix)
    recording = None
    if audio is not None:   # read (and refuse) the recording before the long render
        if suffix != ".mp4":
            raise CrossmapError(f"{out}: a {suffix} movie has no sound; write an .mp4 to play the recording")
        recording = read_recording(audio)
    elif offset is not None:
        raise CrossmapError("offset is the recording's time at the first frame: it needs audio=")
    fps = curves.fps if fps is None else check_fps(fps)
    X = None if captured is None else _captured_points(captured, curves, rig, beside)
    if fps == curves.fps:
        n_out, source = curves.n_frames, np.arange(curves.n_frames, dtype=np.float64)
    else:
        n_out = max(1, int(round(curves.duration * fps)))
        source = np.minimum(np.arange(n_out) * curves.fps / fps, curves.n_frames - 1)
    frames = np.arange(curves.n_frames)
    W = np.column_stack([np.interp(source, frames, w[:, k]) for k in range(rig.n_controls)])
    if X is not None:
        X = X[np.rint(source).astype(np.int64)]

    pv = _pyvista()
    theme = pv.themes.Theme()
    theme.multi_samples = 0  # software rendering here: MSAA would double the time per frame
    plotter = pv.Plotter(off_screen=True, window_size=size, theme=theme)
    try:
        plotter.set_background("white")
        mesh = polydata(rig.V.copy(), rig.F)   # its points are overwritten every frame: not the rig's own V
        add_face(plotter, mesh, rig)
        corners = [rig.V.min(axis=0), rig.V.max(axis=0)]
        markers = None
        if X is not None:
            markers = pv.PolyData(np.nan_to_num(X[0]))
            plotter.add_mesh(markers, color="#1f6fb4", point_size=max(4.0, size[1] / 80),
                             render_points_as_spheres=True)
            corners += [np.nanmin(X.reshape(-1, 3), axis=0), np.nanmax(X.reshape(-1, 3), axis=0)]
        lo, hi = np.min(corners, axis=0), np.max(corners, axis=0)
        centre, extent = (lo + hi) / 2, float(np.max(hi - lo))
        plotter.camera_position = [tuple(centre + np.array([0.25, 0.12, 2.8]) * extent), tuple(centre), (0, 1, 0)]
        plotter.reset_camera(bounds=np.column_stack([lo, hi]).ravel())
        plotter.camera.zoom(zoom)
        light_kit(plotter, centre, extent)
        clock = f"{curves.start + curves.duration:6.2f} s"   # the widest time the label shows
        label = add_caption(plotter, f"{title}\n{clock}" if title else clock, size, font_size=10)
        heading = label.GetInput()[:-len(clock)]
        with scratch_file(suffix) as scratch:
            writer = _movie_writer(scratch, suffix, size, fps)
            try:
                chunks = rig.iter_evaluate(W, chunk=64)
                bar = track(range(n_out), desc="frames", unit="frame", enabled=progress)
                for span, V in chunks:
                    for i, f in zip(range(len(V)), bar):
                        mesh.points[:] = V[i]
                        mesh.Modified()
                        if markers is not None:
                            shown = X[f][np.isfinite(X[f]).all(axis=1)]
                            markers.copy_from(pv.PolyData(shown if len(shown) else np.empty((0, 3))))
                        label.SetInput(f"{heading}{curves.start + source[f] / curves.fps:6.2f} s")
                        plotter.render()
                        writer.send(np.ascontiguousarray(plotter.screenshot(return_img=True)[:, :, :3]))
            finally:
                writer.close()
            if recording is not None:
                with scratch_file(suffix) as voiced:
                    mux_audio(scratch, recording, curves.start if offset is None else float(offset), n_out / fps,
                              voiced)
                    shutil.move(voiced, scratch)
            with open(scratch, "rb") as movie, atomic_file(out, "wb") as f:
                shutil.copyfileobj(movie, f)
    finally:
        plotter.close()
    return out
