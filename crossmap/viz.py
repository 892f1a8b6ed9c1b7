"""Pictures: pyvista off-screen renders of rigs and deformations.

Everything renders off screen (no display needed); images are written atomically as PNG.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .io.atomic import atomic_file
from .rig import Rig

__all__ = ["polydata", "render_shape_grid"]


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
        label = "neutral" if i == 0 else rig.names[i - 1]
        if i:
            w[i - 1] = 1.0
        V = rig.evaluate(w)
        mesh = polydata(V, rig.F)
        mesh["displacement"] = np.linalg.norm(V - rig.V, axis=1)
        plotter.add_mesh(mesh, scalars="displacement", cmap="YlOrRd", clim=(0, disp_max),
                         smooth_shading=True, show_scalar_bar=False, specular=0.15)
        if i == 0 and title:
            label = f"{title}: {label}"
        plotter.add_text(label, font_size=9, color="black", position=(8, panel[1] - 22))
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
