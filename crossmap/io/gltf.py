"""glTF 2.0 rigs (``.glb`` binary, ``.gltf`` JSON) with morph targets, through pygltflib.

Writing: one named mesh, one triangle primitive with ``POSITION`` and ``NORMAL`` (so viewers shade
it smoothly; and ``COLOR_0`` darkening the ``mouth_socket`` region when the rig has one, so an open
mouth shows its inside) plus one target per control holding the ``POSITION`` and ``NORMAL`` displacements,
target names in ``mesh.extras.targetNames`` (the convention three.js and Blender read). glTF is in
metres, so positions are converted from the rig's units; crossmap's own extras
(``mesh.extras.crossmap``: units, ranges, regions, sites, polygon size) make the round trip exact
up to float32, quads included.

Animation: ``save(curves, "take.glb", rig=rig)`` writes the rig as above plus one animation with
one ``weights`` channel on the mesh's node: a LINEAR sampler whose input is the key times
(float32 seconds, strictly increasing, with min/max) and whose output holds, per key, the weight
of every morph target in target order (keys x targets floats). One channel animates all of a
mesh's weights, so controls without a curve are written as zeros. ``reduce=TOL`` keeps only the
keys a linear interpolation needs (one keyframe set for all targets, as the single sampler requires).

Reading: the first mesh that has morph targets; its triangle primitives are concatenated.
"""

from __future__ import annotations

import base64
import struct
from pathlib import Path

import numpy as np
import pygltflib

from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError, FormatError
from crossmap.io.keyframes import check_tolerance, reduce_keyframes
from crossmap.core.rig import Rig, Sites, triangulate
from crossmap.validation import UNITS, check_curves_not_empty, check_units, reading
from crossmap.io.objdir import rig_metadata
from crossmap.io.registry import register_format

__all__ = ["load_gltf", "save_glb", "save_gltf", "rig_to_gltf", "curves_to_gltf",
           "save_glb_animation", "save_gltf_animation", "vertex_normals"]
SKIN = [0.80, 0.60, 0.50, 1.0]  # linear RGBA
# the inside of the mouth (sRGB), here and in the renders (the viz scene's SOCKET is this one)
SOCKET = (92, 38, 40)
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
               5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def _buffer_bytes(gltf: pygltflib.GLTF2, path: Path, index: int) -> bytes:
    buf = gltf.buffers[index]
    if buf.uri is None:
        blob = gltf.binary_blob()
        if blob is None:
            raise FormatError(path, f"buffer {index} has no uri and the file has no binary chunk")
        return blob
    if buf.uri.startswith("data:"):
        return base64.b64decode(buf.uri.split(",", 1)[1])
    try:
        return (path.parent / buf.uri).read_bytes()
    except OSError as e:
        raise FormatError(path, f"external buffer {buf.uri!r} next to the file cannot be read "
                                f"({e.strerror})") from None


def _read_accessor(gltf, path: Path, index: int, cache: dict) -> np.ndarray:
    acc = gltf.accessors[index]
    if acc.sparse is not None:
        raise FormatError(path, f"accessor {index} is sparse, which this reader does not support")
    if acc.bufferView is None:
        raise FormatError(path, f"accessor {index} has no bufferView")
    if acc.componentType not in _COMPONENTS or acc.type not in _WIDTH:
        raise FormatError(path, f"accessor {index}: unsupported {acc.type}/{acc.componentType}")
    if acc.normalized:
        raise FormatError(path, f"accessor {index} is normalized (quantized); not supported")
    view = gltf.bufferViews[acc.bufferView]
    if view.buffer not in cache:
        cache[view.buffer] = _buffer_bytes(gltf, path, view.buffer)
    dtype = np.dtype(_COMPONENTS[acc.componentType])
    width = _WIDTH[acc.type]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    stride = view.byteStride or dtype.itemsize * width
    data = cache[view.buffer]
    need = start + stride * (acc.count - 1) + dtype.itemsize * width if acc.count else start
    if need > len(data):
        raise FormatError(path, f"accessor {index} runs past the end of its buffer (truncated file?)")
    arr = np.ndarray((acc.count, width), dtype=dtype, buffer=data, offset=start,
                     strides=(stride, dtype.itemsize))
    return np.array(arr, dtype=np.float64 if dtype.kind == "f" else np.int64)


def _check_glb_header(path: Path) -> None:
    """GLB header (magic ``glTF``, container version 2, length within the file) and a JSON first chunk."""
    with open(path, "rb") as f:
        head = f.read(20)
    if len(head) < 12 or head[:4] != b"glTF":
        raise FormatError(path, "not a GLB file (no 'glTF' magic in the first 4 bytes)")
    version, length = struct.unpack("<II", head[4:12])
    if version != 2:
        raise FormatError(path, f"GLB container version {version}; only glTF 2.0 (version 2) is supported")
    if length > path.stat().st_size:
        raise FormatError(path, f"truncated GLB: header promises {length} bytes, file has {path.stat().st_size}")
    if len(head) < 20 or head[16:20] != b"JSON":
        raise FormatError(path, "corrupt GLB: the first chunk is not the JSON chunk")
    (json_length,) = struct.unpack("<I", head[12:16])
    if 20 + json_length > length:
        raise FormatError(path, f"corrupt GLB: JSON chunk of {json_length} bytes runs past the file")


def load_gltf(path: str | Path, units: str | None = None) -> Rig:
    """Load a rig from the first morph-target mesh of a ``.glb`` or ``.gltf`` file.

    ``units`` overrides the units the file's numbers are in (metres by the glTF specification);
    a file crossmap wrote comes back in the units it was written from.
    """
    path = Path(path)
    if units is not None:
        check_units(units, what="units option")
    with reading(path):
        if path.suffix.lower() == ".glb":
            _check_glb_header(path)
        path.open("rb").close()  # an unreadable file is an access error, not a format error
    try:
        gltf = pygltflib.GLTF2().load(str(path))
    except Exception as e:  # pygltflib raises bare Exceptions and JSON/struct errors alike
        raise FormatError(path, f"not a readable glTF 2.0 file ({type(e).__name__}: {e})") from None
    if gltf is None:
        raise FormatError(path, "not a readable glTF 2.0 file")
    try:
        with reading(path):
            return _rig_from_gltf(gltf, path, units)
    except FormatError:
        raise
    except (TypeError, IndexError, KeyError, AttributeError, ValueError) as e:  # dangling indices etc.
        raise FormatError(path, f"malformed glTF structure ({type(e).__name__}: {e})") from None


def _rig_from_gltf(gltf: pygltflib.GLTF2, path: Path, units: str | None) -> Rig:
    mesh = next((m for m in gltf.meshes if any(p.targets for p in m.primitives)), None)
    if mesh is None:
        raise FormatError(path, "no mesh with morph targets")
    n_targets = {len(p.targets or []) for p in mesh.primitives}
    if len(n_targets) != 1:
        raise FormatError(path, "primitives of the morph mesh have different target counts")
    cache: dict = {}
    Vs, Fs, Bs, offset = [], [], [], 0
    for prim in mesh.primitives:
        if prim.mode not in (None, 4):
            raise FormatError(path, f"primitive mode {prim.mode} is not TRIANGLES")
        Vp = _read_accessor(gltf, path, prim.attributes.POSITION, cache)
        Fp = (_read_accessor(gltf, path, prim.indices, cache).reshape(-1, 3) if prim.indices is not None
              else np.arange(len(Vp)).reshape(-1, 3))
        Bp = [_read_accessor(gltf, path, t["POSITION"], cache) for t in prim.targets]
        Vs.append(Vp)
        Fs.append(Fp + offset)
        Bs.append(np.stack(Bp))
        offset += len(Vp)
    V, F, B = np.concatenate(Vs), np.concatenate(Fs), np.concatenate(Bs, axis=1)
    extras = mesh.extras if isinstance(mesh.extras, dict) else {}
    names = extras.get("targetNames") or [f"target_{k:03d}" for k in range(len(B))]
    if len(names) != len(B):
        raise FormatError(path, f"extras.targetNames has {len(names)} names for {len(B)} targets")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise FormatError(path, f"duplicate target names: {', '.join(dup)}")
    ours = extras.get("crossmap", {})
    if units is None:  # metres on disk, shown in the units crossmap wrote the rig from
        units = ours.get("units", "m")
        if units not in UNITS:
            raise FormatError(path, f"mesh.extras.crossmap.units is {units!r}; expected one of {', '.join(UNITS)}")
        V, B = V / UNITS[units], B / UNITS[units]
    if ours.get("polygon_corners") == 4 and len(F) % 2 == 0:
        F = np.column_stack([F[0::2], F[1::2, 2]])  # undo the fan split of save_gltf
    try:
        sites = Sites.from_dict(ours.get("sites", {}), F.shape[1])
        return Rig(V, F, B, names, ranges=ours.get("ranges"), regions=ours.get("regions"),
                   sites=sites, units=units)
    except CrossmapError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise FormatError(path, f"malformed mesh.extras.crossmap ({type(e).__name__}: {e})") from None


class _BlobBuilder:
    """Packs arrays into one binary buffer with 4-byte alignment, one bufferView each."""

    def __init__(self, gltf: pygltflib.GLTF2, initial: bytes = b""):
        assert len(initial) % 4 == 0
        self.gltf, self.chunks, self.size = gltf, [initial], len(initial)

    def add(self, arr: np.ndarray, gltf_type: str, target: int | None, minmax: bool = False) -> int:
        data = np.ascontiguousarray(arr).tobytes()
        self.gltf.bufferViews.append(pygltflib.BufferView(
            buffer=0, byteOffset=self.size, byteLength=len(data), target=target))
        pad = (-len(data)) % 4
        self.chunks.append(data + b"\0" * pad)
        self.size += len(data) + pad
        ctype = {np.float32: 5126, np.uint32: 5125}[arr.dtype.type]
        acc = pygltflib.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=ctype,
                                 count=len(arr), type=gltf_type)
        if minmax:
            acc.min = np.atleast_1d(arr.min(axis=0)).astype(float).tolist()
            acc.max = np.atleast_1d(arr.max(axis=0)).astype(float).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def finish(self) -> None:
        """Make the packed arrays the document's one buffer (the GLB binary chunk)."""
        data = b"".join(self.chunks)
        if self.gltf.buffers:
            self.gltf.buffers[0].byteLength = len(data)
        else:
            self.gltf.buffers.append(pygltflib.Buffer(byteLength=len(data)))
        self.gltf.set_binary_blob(data)


def vertex_normals(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals.

    Parameters
    ----------
    V : (n_verts, 3) float64
    T : (n_tris, 3) int64

    Returns
    -------
    (n_verts, 3) float64; a vertex on no triangle (or only degenerate ones) gets +z, so every
    normal is a unit vector as glTF requires.
    """
    face = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])  # length = 2 x area
    N = np.zeros_like(V)
    for c in range(3):
        np.add.at(N, T[:, c], face)
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return np.where(length > 0, N / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])


def _socket_colours(rig: Rig) -> np.ndarray:
    """(n_verts, 3) float32 ``COLOR_0``: 1 on the skin, the darker mouth socket :data:`SOCKET` on
    the ``mouth_socket`` region (glTF multiplies the material's base colour by it, both linear)."""
    srgb = np.asarray(SOCKET, dtype=np.float64) / 255.0
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    colours = np.ones((rig.n_verts, 3), dtype=np.float32)
    colours[rig.regions["mouth_socket"]] = np.clip(linear / np.asarray(SKIN[:3]), 0.0, 1.0)
    return colours


def rig_to_gltf(rig: Rig, name: str = "face") -> pygltflib.GLTF2:
    """Build the glTF document (with its binary blob set) for ``rig``; ``name`` names the mesh
    and its node."""
    s = UNITS[rig.units]
    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator="crossmap"))
    blob = _BlobBuilder(gltf)
    T = triangulate(rig.F)
    i_idx = blob.add(T.astype(np.uint32).reshape(-1), "SCALAR", pygltflib.ELEMENT_ARRAY_BUFFER)
    i_pos = blob.add((rig.V * s).astype(np.float32), "VEC3", pygltflib.ARRAY_BUFFER, minmax=True)
    N0 = vertex_normals(rig.V, T)
    i_nrm = blob.add(N0.astype(np.float32), "VEC3", pygltflib.ARRAY_BUFFER)
    targets = [{"POSITION": blob.add((d * s).astype(np.float32), "VEC3", pygltflib.ARRAY_BUFFER, minmax=True),
                "NORMAL": blob.add((vertex_normals(rig.V + d, T) - N0).astype(np.float32), "VEC3",
                                   pygltflib.ARRAY_BUFFER)}
               for d in rig.B]
    meta = rig_metadata(rig)
    ours = {"units": rig.units, "ranges": rig.ranges.tolist(), "regions": meta["regions"],
            "sites": meta["sites"], "polygon_corners": int(rig.F.shape[1])}
    # A matte skin tone: without a material viewers show flat white, which hides the shape.
    gltf.materials.append(pygltflib.Material(name="skin", pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
        baseColorFactor=SKIN, metallicFactor=0.0, roughnessFactor=0.65)))
    attributes = pygltflib.Attributes(POSITION=i_pos, NORMAL=i_nrm)
    if len(rig.regions.get("mouth_socket", ())):
        attributes.COLOR_0 = blob.add(_socket_colours(rig), "VEC3", pygltflib.ARRAY_BUFFER)
    prim = pygltflib.Primitive(attributes=attributes, indices=i_idx,
                               targets=targets, mode=pygltflib.TRIANGLES, material=0)
    gltf.meshes.append(pygltflib.Mesh(name=name, primitives=[prim], weights=[0.0] * rig.n_controls,
                                      extras={"targetNames": list(rig.controls), "crossmap": ours}))
    gltf.nodes.append(pygltflib.Node(mesh=0, name=name))
    gltf.scenes.append(pygltflib.Scene(nodes=[0]))
    gltf.scene = 0
    blob.finish()
    return gltf


def curves_to_gltf(curves: Curves, rig: Rig, name: str = "face", reduce: float | None = None) -> pygltflib.GLTF2:
    """The glTF document of :func:`rig_to_gltf` plus the curves as a morph-weights animation.

    Parameters
    ----------
    curves : Curves
        Names must be controls of ``rig``; the rig's other controls are animated at 0.
    rig : Rig
    name : str
        Names the mesh, its node and the animation.
    reduce : float, optional
        Keep only the keys a linear interpolation needs to reproduce every target's weight
        within this tolerance (:func:`crossmap.io.keyframes.reduce_keyframes`, one keyframe set).
    """
    if not isinstance(rig, Rig):
        raise CrossmapError(f"rig= must be a crossmap.Rig, got {type(rig).__name__}")
    w = rig.weights_from(curves)
    check_curves_not_empty(curves, "glb")
    if curves.start < 0:
        raise CrossmapError(f"glb: the curves start at {curves.start:g} s; glTF key times must be >= 0")
    keep = np.arange(curves.n_frames) if reduce is None else \
        reduce_keyframes(curves.times, curves.values, check_tolerance(reduce))
    times = curves.times[keep].astype(np.float32)
    if (np.diff(times) <= 0).any():
        raise CrossmapError(f"glb: {curves.fps:g} fps key times from {curves.start:g} s are not strictly "
                            "increasing in float32 seconds; start the curves nearer 0")
    gltf = rig_to_gltf(rig, name)
    blob = _BlobBuilder(gltf, gltf.binary_blob())
    i_time = blob.add(times, "SCALAR", None, minmax=True)
    i_weight = blob.add(w[keep].astype(np.float32).reshape(-1), "SCALAR", None)
    blob.finish()
    gltf.animations.append(pygltflib.Animation(
        name=name,
        samplers=[pygltflib.AnimationSampler(input=i_time, output=i_weight, interpolation="LINEAR")],
        channels=[pygltflib.AnimationChannel(sampler=0, target=pygltflib.AnimationChannelTarget(
            node=0, path="weights"))]))
    return gltf


def _write_glb(gltf: pygltflib.GLTF2, stream) -> None:
    for chunk in gltf.save_to_bytes():
        stream.write(chunk)


def _write_gltf(gltf: pygltflib.GLTF2, stream) -> None:
    gltf.convert_buffers(pygltflib.BufferFormat.DATAURI)
    stream.write(gltf.to_json(separators=(",", ":")).encode())


def save_glb(rig: Rig, stream, name: str = "face") -> None:
    """Write ``rig`` as binary glTF (``.glb``) to a binary stream."""
    _write_glb(rig_to_gltf(rig, name), stream)


def save_gltf(rig: Rig, stream, name: str = "face") -> None:
    """Write ``rig`` as JSON glTF (``.gltf``, buffer embedded as a data URI) to a binary stream."""
    _write_gltf(rig_to_gltf(rig, name), stream)


def save_glb_animation(curves: Curves, stream, *, rig: Rig, name: str = "face", reduce: float | None = None) -> None:
    """Write ``rig`` animated by ``curves`` as binary glTF (``.glb``); see :func:`curves_to_gltf`."""
    _write_glb(curves_to_gltf(curves, rig, name, reduce), stream)


def save_gltf_animation(curves: Curves, stream, *, rig: Rig, name: str = "face",
                        reduce: float | None = None) -> None:
    """Write ``rig`` animated by ``curves`` as JSON glTF (``.gltf``); see :func:`curves_to_gltf`."""
    _write_gltf(curves_to_gltf(curves, rig, name, reduce), stream)


register_format("glb", [".glb"], load=load_gltf, save={Rig: save_glb, Curves: save_glb_animation}, reads=(Rig,))
register_format("gltf", [".gltf"], load=load_gltf, save={Rig: save_gltf, Curves: save_gltf_animation},
                reads=(Rig,))
