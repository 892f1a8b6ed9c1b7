"""Pictures and movies, rendered off screen (no display needed).

:mod:`~crossmap.viz.render` (a rig's shapes in a grid, a retarget's fit against its capture: PNG),
:mod:`~crossmap.viz.movie` (``animate``: a take as ``.mp4`` with the recording's sound, or ``.gif``),
:mod:`~crossmap.viz.scene` (the three-point lights, skin and mouth-socket colours, captions fitted to
their panels), :mod:`~crossmap.viz.soundtrack` (a recording trimmed and muxed as AAC; a movie's
streams as ffmpeg decodes them) and :mod:`~crossmap.viz.plotstyle` (curve plots in which no two
curves look alike). pyvista and matplotlib load on first use, not on import.
"""

from crossmap.viz.movie import MOVIE_SUFFIXES, animate
from crossmap.viz.render import polydata, render_fit, render_shape_grid

__all__ = ["polydata", "render_shape_grid", "animate", "render_fit", "MOVIE_SUFFIXES"]
