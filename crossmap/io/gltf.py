"""glTF 2.0 rigs (``.glb`` binary, ``.gltf`` JSON) with morph targets, through pygltflib.

Writing: one mesh, one triangle primitive, ``POSITION`` plus one ``POSITION`` displacement target
per control, target names in ``mesh.extras.targetNames`` (the convention three.js and Blender
read). glTF is in metres, so positions are converted from the rig's units; crossmap's own extras
(``mesh.extras.crossmap``: units, ranges, regions, sites, polygon size) make the round trip exact
up to float32, quads included.

Reading: the first mesh that has morph targets; its triangle primitives are concatenated.
"""

from __future__ import annotations

import base64
import struct
from pathlib import Path

import numpy as np
import pygltflib

from ..errors import FormatError, RigError
from ..rig import Rig, Sites, triangulate
from .atomic import atomic_file
from .objdir import rig_metadata

__all__ = ["load_gltf", "save_gltf"]

METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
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
    except OSError:
        raise FormatError(path, f"external buffer {buf.uri!r} not found next to the file") from None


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


def load_gltf(path: str | Path) -> Rig:
    """Load a rig from the first morph-target mesh of a ``.glb`` or ``.gltf`` file."""
    path = Path(path)
    if path.suffix.lower() == ".glb" and path.is_file():
        _check_glb_header(path)
    try:
        gltf = pygltflib.GLTF2().load(str(path))
    except FileNotFoundError:
        raise FormatError(path, "file not found") from None
    except Exception as e:  # pygltflib raises bare Exceptions and JSON/struct errors alike
        raise FormatError(path, f"not a readable glTF 2.0 file ({type(e).__name__}: {e})") from None
    if gltf is None:
        raise FormatError(path, "not a readable glTF 2.0 file")
    try:
        return _rig_from_gltf(gltf, path)
    except FormatError:
        raise
    except (TypeError, IndexError, KeyError, AttributeError, ValueError) as e:  # dangling indices etc.
        raise FormatError(path, f"malformed glTF structure ({type(e).__name__}: {e})") from None


def _rig_from_gltf(gltf: pygltflib.GLTF2, path: Path) -> Rig:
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
    units = ours.get("units", "m")
    scale = 1.0 / METRES.get(units, 1.0)
    V, B = V * scale, B * scale
    if ours.get("polygon_corners") == 4 and len(F) % 2 == 0:
        F = np.column_stack([F[0::2], F[1::2, 2]])  # undo the fan split of save_gltf
    try:
        sites = Sites.from_dict(ours.get("sites", {}), F.shape[1])
        return Rig(V, F, B, names, ranges=ours.get("ranges"), regions=ours.get("regions"),
                   sites=sites, units=units)
    except RigError as e:
        raise FormatError(path, str(e)) from None
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise FormatError(path, f"malformed mesh.extras.crossmap ({type(e).__name__}: {e})") from None


class _BlobBuilder:
    """Packs arrays into one binary buffer with 4-byte alignment, one bufferView each."""

    def __init__(self, gltf: pygltflib.GLTF2):
        self.gltf, self.chunks, self.size = gltf, [], 0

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
            acc.min = arr.min(axis=0).astype(float).tolist()
            acc.max = arr.max(axis=0).astype(float).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def blob(self) -> bytes:
        return b"".join(self.chunks)


def rig_to_gltf(rig: Rig) -> pygltflib.GLTF2:
    """Build the glTF document (with its binary blob set) for ``rig``."""
    s = METRES[rig.units]
    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator="crossmap"))
    blob = _BlobBuilder(gltf)
    tris = triangulate(rig.F).astype(np.uint32).reshape(-1)
    i_idx = blob.add(tris, "SCALAR", pygltflib.ELEMENT_ARRAY_BUFFER, minmax=False)
    i_pos = blob.add((rig.V * s).astype(np.float32), "VEC3", pygltflib.ARRAY_BUFFER, minmax=True)
    targets = [{"POSITION": blob.add((d * s).astype(np.float32), "VEC3", pygltflib.ARRAY_BUFFER,
                                     minmax=True)} for d in rig.B]
    meta = rig_metadata(rig)
    ours = {"units": rig.units, "ranges": rig.ranges.tolist(), "regions": meta["regions"],
            "sites": meta["sites"], "polygon_corners": int(rig.F.shape[1])}
    prim = pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=i_pos), indices=i_idx,
                               targets=targets, mode=pygltflib.TRIANGLES)
    gltf.meshes.append(pygltflib.Mesh(primitives=[prim], weights=[0.0] * rig.n_controls,
                                      extras={"targetNames": list(rig.names), "crossmap": ours}))
    gltf.nodes.append(pygltflib.Node(mesh=0, name="face"))
    gltf.scenes.append(pygltflib.Scene(nodes=[0]))
    gltf.scene = 0
    data = blob.blob()
    gltf.buffers.append(pygltflib.Buffer(byteLength=len(data)))
    gltf.set_binary_blob(data)
    return gltf


def save_gltf(rig: Rig, path: str | Path) -> None:
    """Write ``rig`` as ``.glb`` (binary) or ``.gltf`` (JSON, embedded buffer), atomically."""
    path = Path(path)
    gltf = rig_to_gltf(rig)
    if path.suffix.lower() == ".glb":
        payload = b"".join(gltf.save_to_bytes())
    else:
        gltf.convert_buffers(pygltflib.BufferFormat.DATAURI)
        payload = gltf.to_json(separators=(",", ":")).encode()
    with atomic_file(path, "wb") as f:
        f.write(payload)


loaders = {".glb": load_gltf, ".gltf": load_gltf}
savers = {(Rig, ".glb"): save_gltf, (Rig, ".gltf"): save_gltf}
