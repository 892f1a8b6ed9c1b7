"""A pinhole camera in front of a rig's face: pyvista renders and their exact back-projection.

Shared by ``tools/tracker_tables.py`` (which derives the landmark tables from MediaPipe run on
renders) and ``benchmarks/trackers.py`` (rendered takes tracked by MediaPipe). The camera looks
along -z at the face from ``distance`` cm with a vertical field of view ``fov`` degrees; a
pixel's landmark is put back on the surface through the render's depth buffer.
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dam.actor.landmarks import Camera as Lens

ROOT = Path(__file__).resolve().parents[1]
TOOL_PYTHON = ROOT / ".tools" / "mediapipe-venv" / "bin" / "python"
WORKER = ROOT / "crossmap" / "mediapipe_worker.py"


@dataclass(frozen=True)
class Camera:
    """Looks from ``centre + (0, 0, distance)`` at ``centre`` through ``lens`` (distance, field of
    view, image size: :class:`dam.actor.landmarks.Camera`)."""

    centre: tuple
    lens: Lens = Lens(distance=45.0, fov=30.0, size=(640, 640))

    @property
    def focal(self) -> float:
        """Focal length in pixels."""
        return self.lens.focal

    @property
    def size(self) -> tuple:
        return self.lens.size

    @property
    def distance(self) -> float:
        return self.lens.distance

    @property
    def fov(self) -> float:
        return self.lens.fov

    @property
    def eye(self) -> np.ndarray:
        return np.asarray(self.centre, dtype=np.float64) + np.array([0.0, 0.0, self.distance])

    def project(self, X) -> np.ndarray:
        """World points (..., 3) -> pixels (u right, v down) and depth in front of the camera, (..., 3)."""
        d = np.asarray(X, dtype=np.float64) - self.eye
        depth = -d[..., 2]
        u = self.size[0] / 2 + self.focal * d[..., 0] / depth
        v = self.size[1] / 2 - self.focal * d[..., 1] / depth
        return np.stack([u, v, depth], axis=-1)

    def unproject(self, u, v, depth) -> np.ndarray:
        """Pixels and depth -> world points (..., 3)."""
        x = (np.asarray(u) - self.size[0] / 2) * depth / self.focal
        y = -(np.asarray(v) - self.size[1] / 2) * depth / self.focal
        return self.eye + np.stack([x, y, -np.asarray(depth, dtype=np.float64)], axis=-1)


def face_camera(rig, distance: float = 45.0, fov: float = 30.0, size=(640, 640)) -> Camera:
    """A camera centred on the rig's face: between the mouth corners and the head-rigid sites."""
    sites = rig.site_neutral()
    centre = np.array([0.0, sites[:, 1].mean(), sites[:, 2].max()])
    return Camera(tuple(centre), Lens(distance, fov, tuple(size)))


def plotter(rig, camera: Camera):
    """An off-screen pyvista plotter showing ``rig``'s neutral through ``camera`` (skin colour, two
    lights); returns ``(plotter, mesh)``: set ``mesh.points`` to pose it."""
    import pyvista as pv

    faces = np.hstack([np.full((len(rig.F), 1), rig.F.shape[1]), rig.F]).ravel()
    mesh = pv.PolyData(rig.V.copy(), faces)
    p = pv.Plotter(off_screen=True, window_size=list(camera.size))
    p.set_background("#3a3f44")
    p.add_mesh(mesh, color="#e0b49a", smooth_shading=True, specular=0.15)
    p.camera.position = tuple(camera.eye)
    p.camera.focal_point = tuple(camera.centre)
    p.camera.up = (0.0, 1.0, 0.0)
    p.camera.view_angle = camera.fov
    p.camera.clipping_range = (camera.distance * 0.3, camera.distance * 3)
    return p, mesh


def render(p, mesh, V) -> tuple[np.ndarray, np.ndarray]:
    """The image (h, w, 3) uint8 and depth (h, w) (NaN off the mesh) of the mesh posed at ``V``."""
    mesh.points = V
    p.render()
    image = np.asarray(p.screenshot(return_img=True))[..., :3].copy()
    depth = -np.asarray(p.get_image_depth(fill_value=np.nan, reset_camera_clipping_range=False))
    return image, depth


def surface_points(camera: Camera, depth: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
    """Normalized MediaPipe landmarks (n, 3) -> the surface points under them (n, 3), through the
    depth buffer (bilinear; NaN where a landmark falls off the mesh)."""
    w, h = camera.size
    u, v = landmarks[:, 0] * w - 0.5, landmarks[:, 1] * h - 0.5
    u0 = np.clip(np.floor(u).astype(int), 0, w - 2)
    v0 = np.clip(np.floor(v).astype(int), 0, h - 2)
    fu, fv = u - u0, v - v0
    d = (depth[v0, u0] * (1 - fu) * (1 - fv) + depth[v0, u0 + 1] * fu * (1 - fv)
         + depth[v0 + 1, u0] * (1 - fu) * fv + depth[v0 + 1, u0 + 1] * fu * fv)
    # depth along the view axis -> the point on the ray through the pixel centre
    return camera.unproject(u + 0.5, v + 0.5, d)


def run_mediapipe(images, fps: float = 25.0) -> np.ndarray:
    """MediaPipe Face Mesh (the tool environment) on images (list of (h, w, 3) uint8):
    landmarks (n, 478, 3), NaN where no face was found."""
    import imageio.v3 as iio

    if not TOOL_PYTHON.exists():
        raise SystemExit(f"{TOOL_PYTHON} is missing: run `make mediapipe` first")
    with tempfile.TemporaryDirectory() as tmp:
        names = []
        for i, image in enumerate(images):
            names.append(str(Path(tmp) / f"f{i:05d}.png"))
            iio.imwrite(names[-1], image)
        out = Path(tmp) / "landmarks.npz"
        subprocess.run([str(TOOL_PYTHON), str(WORKER), *names, "--out", str(out), "--fps", str(fps)], check=True,
                       capture_output=True)
        with np.load(out) as z:
            return z["landmarks"]
