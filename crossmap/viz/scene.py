"""How every render is lit, coloured and captioned (:mod:`crossmap.viz.render`, :mod:`crossmap.viz.movie`).

- :func:`light_kit`: a three-point kit of directional lights instead of VTK's default, whose key
  light from above leaves the lower face and the mouth in shadow: a key light from the camera's
  side and above, a fill from the other side and below (it reaches under the upper lip and into
  the open mouth) and a rim light from behind.
- :func:`face_colours` / :func:`add_face`: skin, and a darker material on the rig's
  ``mouth_socket`` region, so an open mouth reads as a mouth and not as a black hole or a wall
  of skin.
- :func:`toward_eye`: points moved along their line of sight so that, drawn small, they stay in
  front of larger spheres at the same place (the fitted points over the captured ones) and still
  project to exactly the same pixels.
- :func:`add_caption`: a caption that fits its panel: the font shrinks (then lines break between
  words) until VTK's own measurement of the drawn text fits the panel's width.
"""

from __future__ import annotations

import numpy as np

from crossmap.io.gltf import SOCKET  # one mouth-socket colour for the renders and the glTF files

__all__ = ["SKIN", "SOCKET", "FIT_BLUE", "KIT", "light_kit", "face_colours", "add_face", "toward_eye",
           "add_caption", "fit_caption"]

SKIN = (217, 184, 160)      # the skin tone of every render (sRGB)
FIT_BLUE = (31, 111, 180)   # fitted points, drawn unlit so their colour is exact
#: (direction towards the light in the character's frame: +x its left, +y up, +z its front; intensity)
KIT = {"key": ((0.45, 0.30, 0.84), 0.75), "fill": ((-0.70, -0.40, 0.60), 0.60), "rim": ((0.25, 0.65, -0.72), 0.45)}


def light_kit(plotter, centre, extent: float) -> None:
    """Replace the current renderer's lights with the three-point kit :data:`KIT`, aimed at ``centre``."""
    import pyvista as pv

    plotter.remove_all_lights()
    for direction, intensity in KIT.values():
        d = np.asarray(direction, dtype=np.float64)
        light = pv.Light(position=tuple(np.asarray(centre) + 10.0 * extent * d / np.linalg.norm(d)),
                         focal_point=tuple(centre), intensity=intensity, light_type="scene light")
        plotter.add_light(light)


def face_colours(rig) -> np.ndarray:
    """(n_verts, 3) uint8 colours: :data:`SKIN`, and :data:`SOCKET` on the ``mouth_socket`` region."""
    rgb = np.tile(np.asarray(SKIN, dtype=np.uint8), (rig.n_verts, 1))
    if "mouth_socket" in rig.regions:
        rgb[rig.regions["mouth_socket"]] = SOCKET
    return rgb


def add_face(plotter, mesh, rig, **kwargs):
    """Add the character's ``mesh`` (a PolyData of the rig's vertices) in skin and socket colours."""
    mesh["colour"] = face_colours(rig)
    options = dict(scalars="colour", rgb=True, smooth_shading=True, ambient=0.12, diffuse=0.85, specular=0.18,
                   specular_power=18, show_scalar_bar=False)
    return plotter.add_mesh(mesh, **{**options, **kwargs})


def toward_eye(points: np.ndarray, camera, pixels: float, window_height: int) -> np.ndarray:
    """``points (n, 3)`` moved towards the camera's eye by ``pixels`` of screen height at their depth.

    Along the line from each point to the eye, so the projection is unchanged; a point sprite drawn
    ``pixels`` wide around the original place (render_points_as_spheres) then hides it no more.
    """
    eye = np.asarray(camera.position, dtype=np.float64)
    ray = eye - np.asarray(points, dtype=np.float64)
    distance = np.linalg.norm(ray, axis=1, keepdims=True)
    if camera.parallel_projection:
        per_pixel = 2.0 * camera.parallel_scale / window_height
    else:
        per_pixel = 2.0 * distance * np.tan(np.radians(camera.view_angle) / 2.0) / window_height
    return points + ray / distance * np.minimum(pixels * per_pixel, 0.5 * distance)


def _drawn_size(actor, renderer, text: str) -> tuple[float, float]:
    """Width and height in pixels of ``text`` as ``actor`` would draw it (VTK's text renderer)."""
    actor.SetInput(text)
    box = [0.0] * 4
    actor.GetBoundingBox(renderer, box)
    return box[1] - box[0], box[3] - box[2]


def add_caption(plotter, text: str, panel: tuple[int, int], *, font_size: int = 9, margin: int = 8,
                smallest: int = 6, color: str = "black"):
    """Add ``text`` at the top left of the current panel (``panel`` = its (width, height) pixels),
    fitted to the panel's width (:func:`fit_caption`); returns the text actor."""
    actor = plotter.add_text(text, position=(margin, 0), font_size=font_size, color=color)
    fit_caption(actor, plotter.renderer, text, panel, font_size=font_size, margin=margin, smallest=smallest)
    return actor


def fit_caption(actor, renderer, text: str, panel: tuple[int, int], *, font_size: int = 9, margin: int = 8,
                smallest: int = 6) -> str:
    """Set ``actor`` to ``text`` at the largest font size from ``font_size`` down to ``smallest`` whose
    drawn width fits ``panel`` less the margins; when even ``smallest`` is too wide, its lines are
    broken between words. The text's top is ``margin`` pixels below the panel's top.

    Returns the text as set (with the line breaks added)."""
    room = panel[0] - 2 * margin
    prop = actor.GetTextProperty()
    for size in range(font_size, smallest - 1, -1):
        prop.SetFontSize(2 * size)   # pyvista's add_text doubles its font_size the same way
        if _drawn_size(actor, renderer, text)[0] <= room:
            break
    else:
        text = "\n".join(_break(actor, renderer, line, room) for line in text.split("\n"))
    _, height = _drawn_size(actor, renderer, text)
    actor.SetPosition(margin, panel[1] - margin - height)
    return text


def _break(actor, renderer, line: str, room: float) -> str:
    """``line`` broken so each piece fits ``room`` pixels: between clauses (``"; "``, then ``", "``)
    if that is enough, else between words (a word wider than ``room`` stays whole)."""
    for sep in ("; ", ", "):
        rows = _pack(actor, renderer, line.split(sep), sep, room)
        if all(_drawn_size(actor, renderer, row)[0] <= room for row in rows):
            return "\n".join(rows)
    return "\n".join(_pack(actor, renderer, line.split(" "), " ", room))


def _pack(actor, renderer, pieces, sep: str, room: float) -> list[str]:
    """Rows of ``pieces`` joined by ``sep``, each as long as still fits ``room`` (greedy)."""
    rows = []
    for piece in pieces:
        if rows and _drawn_size(actor, renderer, rows[-1] + sep + piece)[0] <= room:
            rows[-1] += sep + piece
        else:
            if rows:
                rows[-1] += sep.rstrip()   # the clause's comma or semicolon ends its line
            rows.append(piece)
    return rows
