"""The characters' heads: proportions, the parametric head surface and its mesh, marker sites.

Each head is a latitude/longitude surface (y up, z forward, character's left = +x, cm) shaped by
smooth feature bumps (nose, brow, cheeks, lips, chin, ears) and a neck. The mouth is a slit along
the lip line: the upper lip's vertex row and the lower lip's row coincide in the neutral but are
separate vertices, so opening the jaw parts them; a mouth socket closes the slit from behind.

Marker sites use one labelled set for every character (``MARKER_SET``), placed by surface
parameters relative to the mouth, so capture markers with those labels correspond on any head.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CharacterSpec", "CHARACTERS", "BASE_SHAPES", "EXTRA_SHAPES", "MARKER_SET", "HEAD_RIGID_MARKERS",
           "JAW_ANGLE"]


BASE_SHAPES = ("jawOpen", "mouthClose", "mouthPucker", "mouthFunnel", "mouthSmile_L", "mouthSmile_R",
               "mouthStretch_L", "mouthStretch_R", "mouthUpperUp", "mouthLowerDown", "mouthPress")


EXTRA_SHAPES = ("jawForward", "mouthRollUpper", "mouthRollLower", "mouthShrugLower", "cheekPuff")


@dataclass(frozen=True)
class CharacterSpec:
    """Proportions and resolution of one head (lengths in cm, angles in radians)."""

    name: str
    n_lon: int                      # columns around the head (even)
    n_below: int                    # rows from the neck cut up to the lip line
    n_above: int                    # rows from the lip line up to the crown
    radii: tuple = (7.5, 10.5, 9.0)  # ellipsoid semi-axes x, y, z
    mouth_half: float = 0.30        # half the mouth's angular width
    mouth_lat: float = -0.38        # latitude of the lip line
    jaw_taper: float = 0.25         # narrowing of the lower face
    chin: float = 0.8               # chin bump height
    nose: float = 2.2               # nose bump height
    lips: float = 0.7               # lip protrusion
    brow: float = 0.6
    cheeks: float = 0.5
    eyes: float = 0.8               # eye-socket depth
    ears: float = 1.2
    neck_radius: float = 4.8
    extra_shapes: tuple = ()
    lon_warp: float = 0.55          # >0 packs columns toward the face
    lat_warp: float = 0.55          # >0 packs rows toward the lip line


CHARACTERS = {
    spec.name: spec for spec in [
        CharacterSpec("moss", n_lon=36, n_below=12, n_above=20, radii=(8.0, 9.5, 8.5), mouth_half=0.36,
                      nose=1.4, lips=0.9, chin=0.4, ears=1.6, jaw_taper=0.1),
        CharacterSpec("juniper", n_lon=88, n_below=22, n_above=36, radii=(7.2, 10.8, 8.8),
                      mouth_half=0.34, nose=2.6, lips=0.8, chin=0.9, jaw_taper=0.3,
                      extra_shapes=("jawForward",)),
        CharacterSpec("bram", n_lon=100, n_below=26, n_above=40, radii=(8.6, 10.2, 9.4),
                      mouth_half=0.33, nose=3.0, lips=0.6, chin=1.3, jaw_taper=-0.05, brow=1.1,
                      neck_radius=6.2, extra_shapes=("jawForward", "mouthRollLower")),
        CharacterSpec("tilly", n_lon=100, n_below=28, n_above=40, radii=(8.8, 9.8, 8.6),
                      mouth_half=0.32, mouth_lat=-0.34, nose=1.2, lips=0.7, chin=0.5, cheeks=0.9,
                      eyes=1.1, ears=1.8, neck_radius=4.2, jaw_taper=0.35, extra_shapes=EXTRA_SHAPES),
        # The "actor": realistic proportions, the face whose markers the virtual actor records.
        CharacterSpec("actor", n_lon=112, n_below=30, n_above=46, radii=(7.4, 11.0, 9.6),
                      mouth_half=0.35, mouth_lat=-0.40, nose=2.4, lips=0.55, chin=0.9, brow=0.7,
                      cheeks=0.4, eyes=0.7, ears=1.0, neck_radius=5.3, jaw_taper=0.28,
                      extra_shapes=EXTRA_SHAPES),
    ]
}


# Standard labelled marker set: label -> (longitude in mouth half-widths, latitude offset from the
# lip line in radians). Lip sites sit just above / below the lip line, on that lip's own faces.
_LIP = 0.045


MARKER_SET = {
    "ULip_C": (0.0, _LIP), "ULip_L1": (0.4, _LIP), "ULip_L2": (0.75, _LIP * 0.8),
    "ULip_R1": (-0.4, _LIP), "ULip_R2": (-0.75, _LIP * 0.8),
    "LLip_C": (0.0, -_LIP), "LLip_L1": (0.4, -_LIP), "LLip_L2": (0.75, -_LIP * 0.8),
    "LLip_R1": (-0.4, -_LIP), "LLip_R2": (-0.75, -_LIP * 0.8),
    "Corner_L": (1.08, 0.0), "Corner_R": (-1.08, 0.0),
    "UOut_C": (0.0, 0.14), "UOut_L": (0.6, 0.12), "UOut_R": (-0.6, 0.12),
    "LOut_C": (0.0, -0.13), "LOut_L": (0.6, -0.12), "LOut_R": (-0.6, -0.12),
    "Chin_C": (0.0, -0.30), "Chin_L": (0.9, -0.28), "Chin_R": (-0.9, -0.28), "ChinLow_C": (0.0, -0.45),
    "Jaw_L1": (2.4, -0.30), "Jaw_R1": (-2.4, -0.30), "Jaw_L2": (3.4, -0.18), "Jaw_R2": (-3.4, -0.18),
    "Cheek_L1": (1.9, 0.12), "Cheek_R1": (-1.9, 0.12), "Cheek_L2": (2.6, 0.02), "Cheek_R2": (-2.6, 0.02),
    "Cheek_L3": (1.7, 0.30), "Cheek_R3": (-1.7, 0.30), "Naso_L": (1.5, 0.08), "Naso_R": (-1.5, 0.08),
}


# Head-rigid sites: label -> (longitude in radians, latitude in radians), untouched by every shape.
HEAD_RIGID_MARKERS = {
    "Forehead_C": (0.0, 0.75), "Forehead_L": (0.35, 0.70), "Forehead_R": (-0.35, 0.70),
    "NoseBridge": (0.0, 0.38), "Temple_L": (1.05, 0.45), "Temple_R": (-1.05, 0.45),
}


_EYE_LAT = 0.30      # latitude of the eyes, above which the head is rigid


JAW_ANGLE = np.radians(16.0)  # jawOpen at weight 1


_RIGID_LON = 2.0     # behind this longitude the head is rigid


def _warp(u: np.ndarray, b: float) -> np.ndarray:
    """Monotone map of [0, 1] onto itself with slope ``1 - b`` at 0 (density toward 0)."""
    return u - b * np.sin(np.pi * u) / np.pi


def _bump(phi, theta, phi0, theta0, sp, st, power=2):
    return np.exp(-np.abs((phi - phi0) / sp) ** power - ((theta - theta0) / st) ** 2)


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


@dataclass
class _HeadSurface:
    """The head's parameter grid: angles per column/row and the shaping function."""

    spec: CharacterSpec
    lon: np.ndarray = field(init=False)   # (n_lon,) longitude per column, front = 0
    lat: np.ndarray = field(init=False)   # (n_rows,) latitude per row, bottom first
    seam_row: int = field(init=False)

    def __post_init__(self):
        s = self.spec
        t = -np.pi + 2 * np.pi * np.arange(s.n_lon) / s.n_lon
        self.lon = t - s.lon_warp * np.sin(t)  # odd in t: column j mirrors column n_lon - j
        bottom, top = -1.25, 1.42
        below = s.mouth_lat - (s.mouth_lat - bottom) * _warp(np.linspace(1, 0, s.n_below + 1), s.lat_warp)
        above = s.mouth_lat + (top - s.mouth_lat) * _warp(np.linspace(0, 1, s.n_above + 1), s.lat_warp)
        self.lat = np.concatenate([below[:-1], above])
        self.seam_row = s.n_below

    def position(self, phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """(…, 3) surface point for longitude ``phi`` and latitude ``theta``."""
        s = self.spec
        rx, ry, rz = s.radii
        th = theta - s.mouth_lat  # latitude relative to the lip line
        taper = 1 - s.jaw_taper * _smoothstep(s.mouth_lat + 0.3, s.mouth_lat - 0.5, theta)
        x = rx * np.cos(theta) * np.sin(phi) * taper
        y = ry * np.sin(theta)
        z = rz * np.cos(theta) * np.cos(phi) * (1 - 0.5 * s.jaw_taper * _smoothstep(0.0, -0.9, theta))
        front = np.clip(np.cos(phi), 0, None)
        bumps = (s.nose * _bump(phi, th, 0, 0.26, 0.13, 0.12)
                 + 0.6 * s.nose * _bump(phi, th, 0, 0.50, 0.10, 0.20)
                 + s.lips * _bump(phi, th, 0, 0, 1.05 * s.mouth_half, 0.07, power=4)
                 + s.chin * _bump(phi, th, 0, -0.30, 0.32, 0.12)
                 + s.brow * _bump(phi, theta, 0, 0.50, 0.75, 0.08)
                 + s.cheeks * (_bump(np.abs(phi), th, 0.55, 0.15, 0.22, 0.15))
                 - s.eyes * _bump(np.abs(phi), theta, 0.36, _EYE_LAT + 0.05, 0.13, 0.09)
                 - 0.25 * s.lips * _bump(np.abs(phi), th, 1.1 * s.mouth_half, 0, 0.05, 0.05))
        n = np.stack([x / rx**2, y / ry**2, z / rz**2], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        p = np.stack([x, y, z], axis=-1) + (front * bumps)[..., None] * n
        ear = s.ears * _bump(np.abs(phi), theta, np.pi / 2 + 0.15, 0.05, 0.12, 0.16)
        p[..., 0] += np.sign(phi) * ear
        # Neck: below the jaw blend into a vertical cylinder set slightly back.
        w = _smoothstep(-0.75, -1.1, theta)[..., None]
        neck_y = ry * np.sin(-0.75) - 1.8 * ry * (-0.75 - theta).clip(0)
        neck = np.stack([s.neck_radius * np.sin(phi), neck_y,
                         s.neck_radius * np.cos(phi) * 1.05 - 1.5], axis=-1)
        return (1 - w) * p + w * neck

    def fractional(self, phi: float, theta: float) -> tuple[float, float]:
        """Fractional (row, column) of a surface point, by inverting the monotone warps."""
        cols = np.concatenate([self.lon, [np.pi]])
        return (float(np.interp(theta, self.lat, np.arange(len(self.lat)))),
                float(np.interp(phi, cols, np.arange(len(cols)))))


def _left_cell(j: int, n_lon: int) -> bool:
    """Whether grid cell column ``j`` (between columns j and j+1) lies on the +x half."""
    return j >= n_lon // 2


def _head_mesh(surf: _HeadSurface):
    """Vertices, triangles, mirror map and named index sets of the head with its mouth slit."""
    s = surf.spec
    n_lon, n_rows, r0 = s.n_lon, len(surf.lat), surf.seam_row
    PHI, TH = np.meshgrid(surf.lon, surf.lat)
    V = surf.position(PHI, TH).reshape(-1, 3)
    grid = np.arange(n_rows * n_lon).reshape(n_rows, n_lon)
    front = n_lon // 2
    corner = int(round(np.interp(s.mouth_half, surf.lon, np.arange(n_lon)))) - front
    corner = max(corner, 2)
    slit_cols = np.arange(front - corner + 1, front + corner)  # interior columns, corners shared
    upper = grid[r0, slit_cols]
    lower = len(V) + np.arange(len(slit_cols))
    V = np.vstack([V, V[upper]])
    below = grid.copy()                   # rows below the lip line see the lower lip's vertices
    below[r0, slit_cols] = lower
    top_pole = len(V)
    V = np.vstack([V, surf.position(np.array([0.0]), np.array([np.pi / 2]))])

    # Quads split along v00-v11 on the left half (x > 0) and v01-v10 on the right half, so that
    # the triangulation, not only the vertices, is mirror-symmetric.
    faces, cell_face = [], {}
    for i in range(n_rows - 1):
        top = below if i + 1 == r0 else grid  # cells under the lip line end on the lower lip
        for j in range(n_lon):
            jn = (j + 1) % n_lon
            v00, v01, v11, v10 = grid[i, j], grid[i, jn], top[i + 1, jn], top[i + 1, j]
            cell_face[(i, j)] = len(faces)
            if _left_cell(j, n_lon):
                faces += [[v00, v01, v11], [v00, v11, v10]]
            else:
                faces += [[v00, v01, v10], [v01, v11, v10]]
    for j in range(n_lon):
        faces.append([grid[-1, j], grid[-1, (j + 1) % n_lon], top_pole])

    # Mouth socket: rings behind the slit loop, opening into an oval cavity, closed by a fan.
    loop = np.concatenate([[grid[r0, front - corner]], upper, [grid[r0, front + corner]], lower[::-1]])
    side = np.concatenate([[0.0], np.ones(len(upper)), [0.0], -np.ones(len(lower))])
    P = V[loop]
    centre = P.mean(axis=0)
    half_w = np.abs(P[:, 0]).max()
    # The cavity runs mostly backwards, so its walls stay well inside the lips and chin.
    rings, depth = 4, 1.1 * s.radii[2] / 9.0
    prev = loop
    for r in range(1, rings + 1):
        f = r / rings
        ring = P.copy()
        ring[:, 0] = P[:, 0] * (1 - 0.35 * f)
        oval = np.sqrt(np.clip(1 - (P[:, 0] / half_w) ** 2, 0, 1))
        ring[:, 1] = centre[1] + side * oval * half_w * 0.3 * np.sqrt(f)
        ring[:, 2] = P[:, 2] - depth * r
        ids = len(V) + np.arange(len(loop))
        V = np.vstack([V, ring])
        m = len(loop)
        for q in range(m):
            qn = (q + 1) % m
            if P[q, 0] + P[qn, 0] > 0:
                faces += [[prev[q], ids[q], ids[qn]], [prev[q], ids[qn], prev[qn]]]
            else:
                faces += [[prev[q], ids[q], prev[qn]], [ids[q], ids[qn], prev[qn]]]
        prev = ids
    cap = len(V)
    V = np.vstack([V, V[prev].mean(axis=0, keepdims=True)])
    faces += [[prev[(q + 1) % len(prev)], prev[q], cap] for q in range(len(prev))]
    F = np.asarray(faces, dtype=np.int64)

    # Mirror map by construction: column j <-> n_lon - j; the slit and socket are symmetric too.
    mirror = np.empty(len(V), np.int64)
    col = np.arange(n_lon)
    mirror[grid] = grid[:, (n_lon - col) % n_lon]
    mirror[lower] = lower[::-1]
    mirror[top_pole] = top_pole
    m = len(loop)
    # loop order: corner_R, upper (-x to +x), corner_L, lower (+x to -x)
    loop_mirror = np.empty(m, np.int64)
    nu = len(upper)
    loop_mirror[0], loop_mirror[nu + 1] = nu + 1, 0
    loop_mirror[1:nu + 1] = np.arange(nu, 0, -1)
    loop_mirror[nu + 2:] = np.arange(m - 1, nu + 1, -1)
    for r in range(1, rings + 1):
        base = top_pole + 1 + (r - 1) * m
        mirror[base + np.arange(m)] = base + loop_mirror
    mirror[cap] = cap

    socket_ring = np.concatenate([np.repeat(np.arange(1, rings + 1), m), [rings]])
    socket_side = np.concatenate([np.tile(side, rings), [0.0]])
    lat_v = np.concatenate([TH.reshape(-1), TH[r0, slit_cols], [np.pi / 2],
                            np.full(len(V) - top_pole - 1, np.nan)])
    lon_v = np.concatenate([PHI.reshape(-1), PHI[r0, slit_cols], [0.0],
                            np.full(len(V) - top_pole - 1, np.nan)])
    sets = {"upper": upper, "lower": lower,
            "corners": np.array([grid[r0, front + corner], grid[r0, front - corner]]),
            "socket": np.arange(top_pole + 1, len(V)),
            # the socket's back (last two rings and the cap), by half: anchors for the sculptor
            "socket_back_upper": np.flatnonzero((socket_ring >= rings - 1) & (socket_side >= 0)) + top_pole + 1,
            "socket_back_lower": np.flatnonzero((socket_ring >= rings - 1) & (socket_side < 0)) + top_pole + 1,
            "lat": lat_v, "lon": lon_v, "cell_face": cell_face}
    return V, F, mirror, sets


def _site(surf: _HeadSurface, sets, phi: float, theta: float) -> tuple[int, np.ndarray]:
    """Face index and barycentric weights of the surface point at (phi, theta)."""
    row, col = surf.fractional(phi, theta)
    i, j = int(np.floor(row)), int(np.floor(col)) % surf.spec.n_lon
    b, a = row - i, col - np.floor(col)
    f = sets["cell_face"][(i, j)]
    if _left_cell(j, surf.spec.n_lon):  # [v00, v01, v11], [v00, v11, v10] (see _head_mesh)
        if a >= b:
            return f, np.array([1 - a, a - b, b])
        return f + 1, np.array([1 - b, a, b - a])
    if a + b <= 1:  # [v00, v01, v10], [v01, v11, v10]
        return f, np.array([1 - a - b, a, b])
    return f + 1, np.array([1 - b, a + b - 1, 1 - a])
