"""Still pictures: pyvista off-screen renders of a rig's shapes and of a retarget's fit, as PNG.

Everything renders off screen (no display needed); images are written atomically. Lights, the skin
and mouth-socket colours and the captions are :mod:`crossmap.viz.scene`'s.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from crossmap.core.rig import Rig
from crossmap.errors import CrossmapError
from crossmap.io.atomic import atomic_file
from crossmap.validation import convert_units
from crossmap.viz.scene import FIT_BLUE, add_caption, add_face, light_kit, toward_eye

__all__ = ["polydata", "render_shape_grid", "render_fit"]


def _pyvista():
    # Off-screen before the first plotter: VTK then never looks for an X server.
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    import pyvista as pv
    import vtk

    pv.OFF_SCREEN = True
    # Without a display VTK's X window logs "bad X server connection" (with colour codes) before
    # it falls back to off-screen rendering; that is not a problem worth a warning on success.
    vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_ERROR)
    return pv


def polydata(V: np.ndarray, F: np.ndarray):
    """A ``pyvista.PolyData`` for vertices ``V (n_verts, 3)`` and faces ``F (n_faces, 3|4)``."""
    pv = _pyvista()
    return pv.PolyData.from_regular_faces(np.asarray(V, np.float64), np.asarray(F, np.int64))


def render_shape_grid(rig: Rig, path: str | Path, *, title: str = "", cols: int = 6,
                      panel: tuple[int, int] = (320, 320), zoom: float = 1.6) -> Path:
    """Render the neutral and every control at weight 1 in a labelled grid.

    Each panel is coloured by displacement from the neutral (same scale in every panel), from a
    three-quarter front view, so a shape that moves the wrong region stands out.
    """
    pv = _pyvista()
    n = rig.n_controls + 1
    rows = -(-n // cols)
    plotter = pv.Plotter(off_screen=True, shape=(rows, cols),
                         window_size=(cols * panel[0], rows * panel[1]), border=False)
    disp_max = float(np.linalg.norm(rig.B, axis=2).max()) or 1.0
    centre = rig.V.mean(axis=0)
    extent = np.ptp(rig.V, axis=0)
    for i in range(rows * cols):
        plotter.subplot(i // cols, i % cols)
        plotter.set_background("white")
        if i >= n:
            continue
        w = np.zeros(rig.n_controls)
        label = "neutral" if i == 0 else rig.controls[i - 1]
        if i:
            w[i - 1] = 1.0
        V = rig.evaluate(w)
        mesh = polydata(V, rig.F)
        mesh["displacement"] = np.linalg.norm(V - rig.V, axis=1)
        plotter.add_mesh(mesh, scalars="displacement", cmap="YlOrRd", clim=(0, disp_max),
                         smooth_shading=True, show_scalar_bar=False, specular=0.15)
        light_kit(plotter, centre, float(extent.max()))
        if i == 0 and title:
            label = f"{title}: {label}"
        add_caption(plotter, label, panel)
        eye = centre + np.array([0.9, 0.25, 2.6]) * extent.max()
        plotter.camera_position = [tuple(eye), tuple(centre), (0, 1, 0)]
        plotter.reset_camera()
        plotter.camera.zoom(zoom)
    path = Path(path)
    image = plotter.screenshot(return_img=True)
    plotter.close()
    from PIL import Image

    with atomic_file(path, "wb") as f:
        Image.fromarray(image).save(f, format="PNG")
    return path


def _save_png(image: np.ndarray, path: Path) -> Path:
    from PIL import Image

    with atomic_file(path, "wb") as f:
        Image.fromarray(image).save(f, format="PNG")
    return path


def _tracked_surface(F: np.ndarray, vertex_of: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Faces of ``F`` whose corners are all tracked and seen, re-indexed onto the tracks.

    ``vertex_of (n_tracks,)`` is each track's rig vertex (-1: not a vertex track)."""
    track_of = np.full(int(max(F.max(initial=0), vertex_of.max(initial=0))) + 1, -1, dtype=np.int64)
    ok = vertex_of >= 0
    track_of[vertex_of[ok]] = np.flatnonzero(ok)
    T = track_of[F]
    keep = (T >= 0).all(axis=1)
    T = T[keep]
    return T[seen[T].all(axis=1)]


def render_fit(rig: Rig, result, frames: dict, path: str | Path, *, panel: tuple[int, int] = (560, 440),
               vertex_tracks=None, title: str = "") -> Path:
    """Fitted versus captured at a few frames, with a per-point error heatmap in mm.

    One row per frame, two panels: the character posed with the fitted weights, and the captured
    points (markers as spheres; dense vertex tracks also as the captured surface) coloured by
    their distance from the fit, with the fitted positions as small dark points. Markers in the
    character's space (the geometric route) are also drawn on the character, coloured the same
    way. One colour scale (0 to the largest error shown) and one colour bar per row, in mm.

    Parameters
    ----------
    rig : Rig
    result : crossmap.mapper.estimator.Retarget
    frames : dict label -> frame index
        E.g. ``{"worst": 812, "median": 40, "most open": 230}``, drawn top to bottom.
    path : path
        The PNG to write (atomically).
    panel : (width, height)
        Pixels of one panel.
    vertex_tracks : (n_markers,) int, optional
        For dense tracks, each marker's rig vertex (-1 for others): the captured surface is
        drawn from the rig's faces whose corners are all tracked and seen.
    title : str

    Returns
    -------
    Path
    """
    if not frames:
        raise CrossmapError("render_fit needs at least one frame to draw")
    n_frames = result.curves.n_frames
    bad = [f"{k}={f!r}" for k, f in frames.items() if not (isinstance(f, (int, np.integer)) and 0 <= f < n_frames)]
    if bad:
        raise CrossmapError(f"frames must be in [0, {n_frames}): {', '.join(bad)}")
    pv = _pyvista()
    to_mm = float(convert_units(1.0, result.units, "mm"))
    captured = result.base + result.targets
    fitted = result.base + result.fitted
    errors = result.residuals * to_mm
    shown = np.concatenate([errors[f][np.isfinite(errors[f])] for f in frames.values()])
    top = float(np.max(shown)) if len(shown) else 1.0
    top = top if top > 0 else 1.0
    rows = len(frames)
    plotter = pv.Plotter(off_screen=True, shape=(rows, 2), window_size=(2 * panel[0], rows * panel[1]), border=False)
    tracks = None if vertex_tracks is None else np.asarray(vertex_tracks, dtype=np.int64)
    point = max(8.0, panel[1] / 34)
    heat = dict(cmap="inferno_r", clim=(0, top), show_scalar_bar=False)
    try:
        for row, (label, f) in enumerate(frames.items()):
            seen = np.isfinite(errors[f])
            rms = np.sqrt(np.mean(errors[f][seen] ** 2)) if seen.any() else float("nan")
            # one colour bar per row: pyvista shares a bar between meshes whose titles are equal
            # its title is centred over the bar at the panel's right edge: the short one on a narrow panel
            bar = dict(title=("error (mm)" if panel[0] >= 320 else "mm") + " " * row, n_labels=5, fmt="%.2f",
                       color="black", vertical=True,
                       position_x=0.86, position_y=0.1, height=0.8, width=0.07, title_font_size=12,
                       label_font_size=11)
            # left: the character with the fitted weights (and the captured points' errors on it)
            plotter.subplot(row, 0)
            plotter.set_background("white")
            V = rig.evaluate(result.curves.select(rig.controls).values[f])
            mesh = polydata(V, rig.F)
            if result.space == "character" and tracks is not None:
                per_vertex = np.full(rig.n_verts, np.nan)
                ok = seen & (tracks >= 0)
                per_vertex[tracks[ok]] = errors[f][ok]
                mesh["error (mm)"] = per_vertex
                plotter.add_mesh(mesh, scalars="error (mm)", nan_color="#d9b8a0", smooth_shading=True, **heat)
            else:
                add_face(plotter, mesh, rig)
                if result.space == "character" and seen.any():
                    cloud = pv.PolyData(captured[f][seen])
                    cloud["error (mm)"] = errors[f][seen]
                    plotter.add_mesh(cloud, scalars="error (mm)", point_size=point, render_points_as_spheres=True,
                                     **heat)
            head = f"{title}: " if title and row == 0 else ""
            add_caption(plotter, f"{head}{label}: frame {f} ({result.curves.times[f]:.2f} s), fitted", panel)
            _front_camera(plotter, V, zoom=1.25)
            light_kit(plotter, *_framing(V))
            # right: what was captured, coloured by its error
            plotter.subplot(row, 1)
            plotter.set_background("white")
            loose = seen.copy()
            if tracks is not None:
                T = _tracked_surface(rig.F, tracks, seen)
                if len(T):
                    surf = pv.PolyData.from_regular_faces(np.nan_to_num(captured[f]), T)
                    surf["error (mm)"] = np.nan_to_num(errors[f])
                    plotter.add_mesh(surf, scalars="error (mm)", smooth_shading=True, scalar_bar_args=bar,
                                     **{**heat, "show_scalar_bar": True})
                    loose[np.unique(T)] = False   # tracks on no drawn face still show as points
            if loose.any():
                cloud = pv.PolyData(captured[f][loose])
                cloud["error (mm)"] = errors[f][loose]
                small = tracks is not None
                plotter.add_mesh(cloud, scalars="error (mm)", point_size=point / 2 if small else point,
                                 render_points_as_spheres=True, scalar_bar_args=bar,
                                 **{**heat, "show_scalar_bar": not (small and len(T))})
            add_caption(plotter, f"captured ({result.space}): {int(seen.sum())} points, RMS {rms:.2f} mm"
                        + ("" if tracks is not None else "; blue: fit"), (int(0.84 * panel[0]), panel[1]))  # left of the bar
            _front_camera(plotter, captured[f][seen] if seen.any() else V, zoom=1.0)
            light_kit(plotter, *_framing(captured[f][seen] if seen.any() else V))
            if loose.any() and tracks is None:
                # small unlit dots in front of the captured spheres: moved towards the eye along their
                # line of sight (same pixels), or the spheres around them would hide them
                dots = toward_eye(fitted[f][seen], plotter.camera, point, panel[1])
                plotter.add_mesh(pv.PolyData(dots), color=FIT_BLUE, point_size=max(3.0, point / 2.2),
                                 render_points_as_spheres=True, lighting=False, reset_camera=False)
        image = plotter.screenshot(return_img=True)
    finally:
        plotter.close()
    return _save_png(image, Path(path))


def _framing(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The centre of the bounding box of ``points (n, 3)`` and its largest side (1 when flat)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, float(np.max(hi - lo)) or 1.0


def _front_camera(plotter, points: np.ndarray, zoom: float) -> None:
    """A front view (y up, looking down -z) slightly from the character's right, framing ``points``."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, extent = _framing(points)
    plotter.camera_position = [tuple(centre + np.array([0.35, 0.15, 2.8]) * extent), tuple(centre), (0, 1, 0)]
    plotter.reset_camera(bounds=np.column_stack([lo, hi]).ravel())
    plotter.camera.zoom(zoom)
