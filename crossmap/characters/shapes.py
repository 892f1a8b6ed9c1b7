"""The characters' blend shapes, authored as in a sculpting package with deformers.

A few handle regions get a prescribed displacement, a frame region stays put, and everything else
follows the biharmonic interpolation ``igl.harmonic(V, F, b, bc, 2)`` (smooth,
as-rigid-as-possible-looking falloff). ``_R`` shapes are exact mirrors of ``_L`` shapes through
the mesh's own symmetry. Only authoring needs libigl.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crossmap.characters.heads import _EYE_LAT, _RIGID_LON, JAW_ANGLE, CharacterSpec, _bump

__all__ = ["SHAPES"]


class _Sculptor:
    """Authors blend shapes as biharmonic deformations of handle regions."""

    def __init__(self, V, F, mirror, sets, spec: CharacterSpec):
        self.V, self.F, self.mirror, self.sets, self.spec = V, F, mirror, sets, spec
        self.scale = spec.radii[1] / 10.5
        lat, lon = sets["lat"], sets["lon"]
        th = lat - spec.mouth_lat
        with np.errstate(invalid="ignore"):
            self.rigid = np.flatnonzero((lat > _EYE_LAT) | (np.abs(lon) > _RIGID_LON) | (lat < -1.0))
            # Mouth-local shapes keep everything outside an ellipse around the mouth fixed.
            d2 = (lon / (2.6 * spec.mouth_half)) ** 2 + (th / 0.42) ** 2
            self.mouth_frame = np.union1d(self.rigid, np.flatnonzero(d2 > 1))
            # The rigid jaw ends above the under-chin, which stretches between jaw and neck.
            self.jaw = np.flatnonzero((th < -0.06) & (lat > -0.62) & (np.abs(lon) < 1.25))
        # The socket's back is anchored: a free flap would extrapolate under biharmonic solves.
        back = np.union1d(sets["socket_back_upper"], sets["socket_back_lower"])
        self.mouth_frame = np.union1d(self.mouth_frame, back)
        self.jaw = np.union1d(self.jaw, np.union1d(sets["lower"], sets["socket_back_lower"]))
        n_slit = len(sets["upper"])
        u = np.linspace(-1, 1, n_slit + 2)[1:-1]
        self.profile = np.cos(0.5 * np.pi * u)  # 1 at the lip centre, 0 at the corners
        self.u = u

    def solve(self, handles: dict[int, np.ndarray], frame: np.ndarray) -> np.ndarray:
        """Biharmonic displacement field with ``handles`` prescribed and ``frame`` fixed."""
        import igl  # authoring only: reading the committed characters needs no libigl

        hid = np.fromiter(handles, dtype=np.int64)
        fixed = np.setdiff1d(frame, hid)
        b = np.concatenate([hid, fixed])
        bc = np.vstack([np.stack([handles[i] for i in hid]), np.zeros((len(fixed), 3))])
        return igl.harmonic(self.V, self.F, b, bc, 2)

    def lip_handles(self, which: str, disp: np.ndarray) -> dict[int, np.ndarray]:
        return dict(zip(self.sets[which].tolist(), disp))

    def corner_handles(self, side: float, disp) -> dict[int, np.ndarray]:
        """Handles at one mouth corner (+1 = left) and the nearby lip vertices, with a ramp."""
        disp = np.asarray(disp) * self.scale
        corner = self.sets["corners"][0 if side > 0 else 1]
        out = {int(corner): disp}
        ramp = np.clip((side * self.u - 0.4) / 0.6, 0, 1) ** 1.5
        for which in ("upper", "lower"):
            for vid, r in zip(self.sets[which], ramp):
                if r > 0:
                    out[int(vid)] = disp * r
        return out

    def jaw_open(self, angle: float = JAW_ANGLE, forward: float = 0.0):
        hinge = np.array([0.0, -0.05 * self.spec.radii[1], -0.1 * self.spec.radii[2]])
        c, s = np.cos(angle), np.sin(angle)
        R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        P = self.V[self.jaw] - hinge
        disp = P @ R.T - P + np.array([0, 0, forward])
        frame = np.union1d(self.rigid, np.union1d(self.sets["upper"], self.sets["socket_back_upper"]))
        frame = np.union1d(frame, np.flatnonzero((self.sets["lat"] > self.spec.mouth_lat + 0.02)))
        return self.solve(dict(zip(self.jaw.tolist(), disp)), frame)

    def build(self, name: str) -> np.ndarray:
        """The displacement field (n_verts, 3) of shape ``name`` (see :data:`SHAPES`)."""
        if name.endswith("_R"):  # right-side shapes are exact mirrors of their left twins
            return self.mirrored(SHAPES[name[:-1] + "L"](self))
        return SHAPES[name](self)

    def zeros(self) -> np.ndarray:
        """(n_slit, 3) zero displacements, one per lip vertex."""
        return np.zeros((len(self.profile), 3))

    def mirrored(self, D: np.ndarray) -> np.ndarray:
        """Displacement field reflected through x = 0 (the _R twin of an _L shape)."""
        return D[self.mirror] * np.array([-1.0, 1.0, 1.0])


def _jaw_open(sc: _Sculptor) -> np.ndarray:
    return sc.jaw_open()


def _jaw_forward(sc: _Sculptor) -> np.ndarray:
    return sc.jaw_open(angle=0.0, forward=0.6 * sc.scale)


def _mouth_close(sc: _Sculptor) -> np.ndarray:
    """ARKit's corrective: with jawOpen on, it meets the lips halfway."""
    jaw = sc.jaw_open()
    gap = jaw[sc.sets["lower"]] - jaw[sc.sets["upper"]]
    return sc.solve(sc.lip_handles("upper", 0.5 * gap) | sc.lip_handles("lower", -0.5 * gap), sc.mouth_frame)


def _mouth_pucker(sc: _Sculptor) -> np.ndarray:
    d = sc.zeros()
    d[:, 0] = -0.4 * sc.V[sc.sets["upper"], 0]
    d[:, 2] = 0.7 * sc.scale * (0.4 + 0.6 * sc.profile)
    corners = {int(c): np.array([-0.45 * sc.V[c, 0], 0, 0.25 * sc.scale]) for c in sc.sets["corners"]}
    return sc.solve(sc.lip_handles("upper", d) | sc.lip_handles("lower", d) | corners, sc.mouth_frame)


def _mouth_funnel(sc: _Sculptor) -> np.ndarray:
    k, p = sc.scale, sc.profile
    du, dl = sc.zeros(), sc.zeros()
    du[:, 1], dl[:, 1] = 0.45 * k * p, -0.45 * k * p
    du[:, 2] = dl[:, 2] = 0.45 * k * (0.5 + 0.5 * p)
    du[:, 0] = dl[:, 0] = -0.15 * sc.V[sc.sets["upper"], 0]
    return sc.solve(sc.lip_handles("upper", du) | sc.lip_handles("lower", dl), sc.mouth_frame)


def _corner_shape(disp) -> Callable[[_Sculptor], np.ndarray]:
    """A left-corner shape pulling the corner (and the lips near it) by ``disp`` (cm, scaled)."""
    def shape(sc: _Sculptor) -> np.ndarray:
        return sc.solve(sc.corner_handles(1.0, disp), sc.mouth_frame)
    return shape


def _lip_raise(which: str, dy: float) -> Callable[[_Sculptor], np.ndarray]:
    """The ``which`` lip moved up (dy > 0) or down, most at its centre; the other lip held."""
    other = "lower" if which == "upper" else "upper"

    def shape(sc: _Sculptor) -> np.ndarray:
        d = sc.zeros()
        d[:, 1], d[:, 2] = dy * sc.scale * (0.3 + 0.7 * sc.profile), 0.1 * sc.scale
        return sc.solve(sc.lip_handles(which, d), np.union1d(sc.mouth_frame, sc.sets[other]))
    return shape


def _mouth_press(sc: _Sculptor) -> np.ndarray:
    """Lips pressed together: drawn back, thinned, corners tightened."""
    d = sc.zeros()
    d[:, 2] = -0.25 * sc.scale * (0.4 + 0.6 * sc.profile)
    return sc.solve(sc.lip_handles("upper", d) | sc.lip_handles("lower", d), sc.mouth_frame)


def _mouth_roll(which: str) -> Callable[[_Sculptor], np.ndarray]:
    def shape(sc: _Sculptor) -> np.ndarray:
        d = sc.zeros()
        d[:, 2] = -0.4 * sc.scale * sc.profile
        d[:, 1] = (-0.12 if which == "upper" else 0.12) * sc.scale * sc.profile
        return sc.solve(sc.lip_handles(which, d), sc.mouth_frame)
    return shape


def _mouth_shrug_lower(sc: _Sculptor) -> np.ndarray:
    d = sc.zeros()
    d[:, 1], d[:, 2] = 0.25 * sc.scale * (0.5 + 0.5 * sc.profile), 0.2 * sc.scale
    return sc.solve(sc.lip_handles("lower", d), np.union1d(sc.mouth_frame, sc.sets["upper"]))


def _cheek_puff(sc: _Sculptor) -> np.ndarray:
    lat, lon = sc.sets["lat"], sc.sets["lon"]
    with np.errstate(invalid="ignore"):
        cheek = np.flatnonzero(_bump(np.abs(lon), lat - sc.spec.mouth_lat, 0.62, 0.05, 0.12, 0.1) > 0.5)
    n = sc.V[cheek] * np.array([1, 0, 0.3])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return sc.solve(dict(zip(cheek.tolist(), 0.7 * sc.scale * n)), sc.mouth_frame)


#: Shape name -> function authoring it; ``_R`` shapes mirror their ``_L`` entry.
SHAPES = {
    "jawOpen": _jaw_open,
    "jawForward": _jaw_forward,
    "mouthClose": _mouth_close,
    "mouthPucker": _mouth_pucker,
    "mouthFunnel": _mouth_funnel,
    "mouthSmile_L": _corner_shape([0.55, 0.65, -0.35]),
    "mouthStretch_L": _corner_shape([0.6, -0.35, -0.15]),
    "mouthUpperUp": _lip_raise("upper", 0.4),
    "mouthLowerDown": _lip_raise("lower", -0.45),
    "mouthPress": _mouth_press,
    "mouthRollUpper": _mouth_roll("upper"),
    "mouthRollLower": _mouth_roll("lower"),
    "mouthShrugLower": _mouth_shrug_lower,
    "cheekPuff": _cheek_puff,
}
