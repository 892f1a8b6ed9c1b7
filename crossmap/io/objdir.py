"""OBJ-folder rigs: ``neutral.obj`` plus one OBJ per target on the same topology.

An optional ``rig.json`` gives control names and files, ranges, units, regions and marker sites::

    {"format": "crossmap-rig", "version": 1, "units": "cm",
     "controls": [{"name": "jawOpen", "file": "jawOpen.obj", "range": [0, 1]}, ...],
     "regions": {"lips_upper": [...], ...},
     "sites": {"ULip_C": {"face": 12, "bary": [0.2, 0.3, 0.5]}, ...}}

A large face may keep its deltas in one compact file instead of one OBJ per target: rig.json
then says ``"deltas": "deltas.npz"`` and its controls list no ``file`` (:mod:`crossmap.io.deltas`,
written by ``save(rig, folder, deltas="float16")``).

Without it every ``*.obj`` but ``neutral.obj`` is a target named after its file, in name order,
and the units are centimetres unless ``units=`` says otherwise (a warning says when the size is
implausible for that unit). An ICT-FaceKit folder (``manifest.json`` with ``landmarks_68``) also
gets its regions and landmarks as marker sites (:mod:`crossmap.io.ict`).

trimesh's OBJ loader is not used here: it triangulates quads and may merge or reorder vertices,
while a blend-shape target is only meaningful with the neutral's exact vertex order and faces.
Only ``v`` and ``f`` records are read; texture and normal indices are dropped.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from crossmap.core.rig import Rig, Sites, triangulate
from crossmap.errors import CrossmapError, FormatError
from crossmap.io.registry import register_format
from crossmap.validation import check_units, read_json_object, reading, warn_implausible_size

__all__ = ["read_obj", "write_obj", "load_obj_folder", "save_obj_folder"]

RIG_JSON_FORMAT = "crossmap-rig"
RIG_JSON_VERSION = 1


def _parse_faces(path: Path, records: list[str], n_verts: int) -> np.ndarray:
    polys = []
    for rec in records:
        try:
            idx = [int(tok.split("/")[0]) for tok in rec.split()]
        except ValueError:
            raise FormatError(path, f"malformed face record 'f {rec.strip()}'") from None
        if len(idx) < 3:
            raise FormatError(path, f"face with fewer than 3 corners: 'f {rec.strip()}'")
        polys.append([i - 1 if i > 0 else n_verts + i for i in idx])
    sizes = {len(p) for p in polys}
    if len(sizes) == 1 and sizes <= {3, 4}:
        F = np.asarray(polys, dtype=np.int64).reshape(len(polys), -1)
    else:  # mixed or n-gons: a rectangular F needs triangles
        F = np.concatenate([triangulate(np.asarray([p], np.int64)) for p in polys]) if polys \
            else np.zeros((0, 3), np.int64)
    if F.size and (F.min() < 0 or F.max() >= n_verts):
        raise FormatError(path, f"face indices outside the {n_verts} vertices")
    return F


def read_obj(path: str | Path, *, faces: bool = True) -> tuple[np.ndarray, np.ndarray | None, str]:
    """Read vertex positions and polygon faces of one OBJ file.

    Returns
    -------
    V : (n_verts, 3) float64
    F : (n_faces, 3 | 4) int64, or None when ``faces`` is False
    face_text : str
        The raw face records, so targets can be compared with the neutral cheaply.
    """
    path = Path(path)
    try:
        with reading(path):
            text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise FormatError(path, "not a text OBJ file") from None
    v_records, f_records = [], []
    for line in text.splitlines():
        if line.startswith("v "):
            v_records.append(line[2:])
        elif line.startswith("f "):
            f_records.append(line[2:])
    if not v_records:
        raise FormatError(path, "no vertices ('v x y z' records)")
    try:
        V = np.asarray([rec.split()[:3] for rec in v_records], dtype=np.float64)
    except ValueError:
        raise FormatError(path, "malformed vertex record (expected 'v x y z')") from None
    if V.ndim != 2 or V.shape[1] != 3:
        raise FormatError(path, "malformed vertex record (expected 'v x y z')")
    if not np.isfinite(V).all():
        bad = int(np.flatnonzero(~np.isfinite(V).all(axis=1))[0])
        raise FormatError(path, f"vertex {bad} is NaN or infinite")
    F = _parse_faces(path, f_records, len(V)) if faces else None
    return V, F, "\n".join(f_records)


def write_obj(stream, V: np.ndarray, F: np.ndarray | None = None, header: str = "") -> None:
    """Write ``V`` (and 1-based faces ``F``) as OBJ text to a text stream."""
    if header:
        stream.write("".join(f"# {line}\n" for line in header.splitlines()))
    np.savetxt(stream, V, fmt="v %.9g %.9g %.9g")
    if F is not None and len(F):
        np.savetxt(stream, np.asarray(F) + 1, fmt="f" + " %d" * F.shape[1])


def _read_targets(controls, V: np.ndarray, F: np.ndarray, face_text: str) -> np.ndarray:
    """``B (n_controls, n_verts, 3)`` from one target OBJ per control, checked against the neutral."""
    B = np.empty((len(controls), len(V), 3))
    for k, (name, file) in enumerate(controls):
        if not file.is_file():
            raise FormatError(file, f"target {name!r} listed in rig.json is missing")
        Vk, _, fk = read_obj(file, faces=False)
        if len(Vk) != len(V):
            raise FormatError(file, f"topology mismatch: {len(Vk)} vertices, neutral.obj has {len(V)}")
        if fk != face_text:
            Fk = _parse_faces(file, fk.splitlines(), len(Vk))
            if Fk.shape != F.shape:
                raise FormatError(file, f"topology mismatch: {len(Fk)} faces, neutral.obj has {len(F)}")
            raise FormatError(file, "topology mismatch: faces differ from neutral.obj")
        B[k] = Vk - V
    return B


def load_obj_folder(path: str | Path, units: str | None = None) -> Rig:
    """Load a rig from an OBJ folder (see the module docstring for the layout).

    ``units`` overrides the units ``rig.json`` gives (or the centimetre default without one).
    """
    folder = Path(path)
    if units is not None:
        check_units(units, what="units option")
    if not folder.is_dir():
        raise FormatError(folder, "not a folder (an OBJ rig is a folder of OBJ files)")
    with reading(folder):
        objs = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".obj")
    if not objs:
        raise FormatError(folder, "empty rig folder: no .obj files")
    neutral = folder / "neutral.obj"
    if not neutral.is_file():
        raise FormatError(folder, "missing neutral.obj (the rest pose every target is measured from)")
    meta = (read_json_object(folder / "rig.json", format=RIG_JSON_FORMAT, version=RIG_JSON_VERSION,
                             version_key="version") if (folder / "rig.json").is_file() else {})
    if "controls" in meta:
        try:
            controls = [(str(c["name"]), folder / c.get("file", f"{c['name']}.obj")) for c in meta["controls"]]
            ranges = [c.get("range", [0.0, 1.0]) for c in meta["controls"]]
        except (KeyError, TypeError, AttributeError):
            raise FormatError(folder / "rig.json", 'controls must be a list of {"name", "file", "range"} '
                                                   "objects") from None
    else:
        controls = [(p.stem, p) for p in objs if p.name != "neutral.obj"]
        ranges = None
    names = [n for n, _ in controls]
    folded = [n.lower() for n in names]
    dup = sorted({n for n, f in zip(names, folded) if folded.count(f) > 1})
    if dup:
        raise FormatError(folder, f"duplicate target names: {', '.join(dup)}")
    if not controls:
        raise FormatError(folder, "no targets besides neutral.obj")

    V, F, face_text = read_obj(neutral)
    if "deltas" in meta:  # every delta in one compact file (crossmap.io.deltas) instead of one OBJ each
        from crossmap.io.deltas import read_deltas

        B = read_deltas(folder / str(meta["deltas"]), names, len(V), meta.get("units", "cm"))
    else:
        B = _read_targets(controls, V, F, face_text)
    try:
        sites = Sites.from_dict(meta.get("sites", {}), F.shape[1])
    except (KeyError, TypeError, ValueError, AttributeError):
        raise FormatError(folder / "rig.json", 'sites must map labels to {"face": int, "bary": [...]}') from None
    regions = meta.get("regions")
    if not meta and (folder / "manifest.json").is_file():
        from crossmap.io.ict import read_ict_manifest

        regions, sites = read_ict_manifest(folder / "manifest.json", V, F, B, names)
    with reading(folder):
        rig = Rig(V, F, B, names, ranges=ranges, regions=regions, sites=sites,
                  units=units or meta.get("units", "cm"))
    if units is None and "units" not in meta:
        warn_implausible_size(rig.diagonal, rig.units, f"{folder} (no units given, read as {rig.units})")
    return rig


def rig_metadata(rig: Rig) -> dict:
    """The JSON-ready description of ``rig`` beyond its arrays (shared by the OBJ and glTF writers)."""
    return {
        "format": RIG_JSON_FORMAT,
        "version": RIG_JSON_VERSION,
        "units": rig.units,
        "controls": [{"name": n, "file": f"{n}.obj", "range": [float(lo), float(hi)]}
                     for n, (lo, hi) in zip(rig.controls, rig.ranges)],
        "regions": {k: [int(i) for i in v] for k, v in rig.regions.items()},
        "sites": rig.sites.to_dict(),
    }


def save_obj_folder(rig: Rig, folder: Path, deltas: str = "obj") -> None:
    """Fill ``folder`` (the temporary folder :func:`crossmap.io.save` replaces the target with)
    with ``neutral.obj``, the deltas and ``rig.json``.

    ``deltas="obj"`` writes one OBJ per control (what any DCC tool opens); ``"float16"`` writes
    them all to one compact ``deltas.npz`` (:mod:`crossmap.io.deltas`: within half a float16 unit
    in the last place of each coordinate), for a large production face kept in git."""
    if deltas not in ("obj", "float16"):
        raise CrossmapError(f"deltas must be 'obj' or 'float16', got {deltas!r}")
    with open(folder / "neutral.obj", "w", encoding="utf-8") as f:
        write_obj(f, rig.V, rig.F, header="neutral")
    meta = rig_metadata(rig)
    if deltas == "float16":
        from crossmap.io.deltas import DELTAS_FILE, write_deltas

        with open(folder / DELTAS_FILE, "wb") as f:
            write_deltas(f, rig.controls, rig.B, rig.units)
        meta["controls"] = [{k: v for k, v in c.items() if k != "file"} for c in meta["controls"]]
        meta["deltas"] = DELTAS_FILE
    else:
        for name, delta in zip(rig.controls, rig.B):
            with open(folder / f"{name}.obj", "w", encoding="utf-8") as f:
                write_obj(f, rig.V + delta, rig.F, header=name)
    (folder / "rig.json").write_text(json.dumps(meta, indent=1), encoding="utf-8")


register_format("obj-folder", [""], load=load_obj_folder, save={Rig: save_obj_folder},
                folder=True, marker="rig.json")
