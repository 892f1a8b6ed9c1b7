import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import crossmap
from crossmap.errors import FormatError
from crossmap.core.rig import Rig

from fixtures import assert_rigs_equal, CHARACTER_NAMES, grid_rig, ICT, MESHES, VALIDATOR


# -- bad input ------------------------------------------------------------------------------
def test_garbage_and_truncated(tmp_path, rig):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a gltf at all")
    with pytest.raises(FormatError, match="bad.glb: not a GLB file"):
        crossmap.load(bad)
    crossmap.save(rig, tmp_path / "ok.glb")
    data = (tmp_path / "ok.glb").read_bytes()
    (tmp_path / "cut.glb").write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="cut.glb"):
        crossmap.load(tmp_path / "cut.glb")


def _edit_gltf(tmp_path, rig, edit):
    crossmap.save(rig, tmp_path / "r.gltf")
    doc = json.loads((tmp_path / "r.gltf").read_text())
    edit(doc)
    (tmp_path / "r.gltf").write_text(json.dumps(doc))
    return tmp_path / "r.gltf"


def test_no_morph_targets(tmp_path, rig):
    path = _edit_gltf(tmp_path, rig, lambda d: d["meshes"][0]["primitives"][0].pop("targets"))
    with pytest.raises(FormatError, match="no mesh with morph targets"):
        crossmap.load(path)


def test_duplicate_and_miscounted_target_names(tmp_path, rig):
    def dup(d):
        d["meshes"][0]["extras"]["targetNames"] = ["a", "a", "b"]
    with pytest.raises(FormatError, match="duplicate target names: a"):
        crossmap.load(_edit_gltf(tmp_path, rig, dup))

    def short(d):
        d["meshes"][0]["extras"]["targetNames"] = ["a"]
    with pytest.raises(FormatError, match="1 names for 3 targets"):
        crossmap.load(_edit_gltf(tmp_path, rig, short))


def test_malformed_crossmap_extras(tmp_path, rig):
    def bad_sites(d):
        d["meshes"][0]["extras"]["crossmap"]["sites"] = {"a": {"face": 0}}
    with pytest.raises(FormatError, match="malformed mesh.extras.crossmap"):
        crossmap.load(_edit_gltf(tmp_path, rig, bad_sites))


def test_nan_positions_are_rejected(tmp_path):
    rig = grid_rig()
    crossmap.save(rig, tmp_path / "r.glb")
    g = pygltflib.GLTF2().load(str(tmp_path / "r.glb"))
    blob = bytearray(g.binary_blob())
    view = g.bufferViews[g.accessors[g.meshes[0].primitives[0].attributes.POSITION].bufferView]
    blob[view.byteOffset:view.byteOffset + 4] = np.float32(np.nan).tobytes()
    g.set_binary_blob(bytes(blob))
    g.save(str(tmp_path / "nan.glb"))
    with pytest.raises(FormatError, match="nan.glb: V contains NaN"):
        crossmap.load(tmp_path / "nan.glb")


# -- round trips ----------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
@pytest.mark.parametrize("quads", [False, True])
def test_round_trip_within_float32(tmp_path, suffix, quads):
    rig = grid_rig(quads=quads)
    crossmap.save(rig, tmp_path / f"r{suffix}")
    assert_rigs_equal(rig, crossmap.load(tmp_path / f"r{suffix}"), atol=1e-6)


def test_written_glb_follows_the_morph_target_conventions(tmp_path, rig):
    crossmap.save(rig, tmp_path / "r.glb")
    g = pygltflib.GLTF2().load(str(tmp_path / "r.glb"))
    mesh = g.meshes[0]
    assert mesh.extras["targetNames"] == list(rig.controls)
    assert len(mesh.weights) == rig.n_controls
    for t in mesh.primitives[0].targets:
        acc = g.accessors[t["POSITION"]]
        assert acc.min is not None and acc.max is not None and acc.type == "VEC3"
    pos = g.accessors[mesh.primitives[0].attributes.POSITION]
    np.testing.assert_allclose(pos.max, rig.V.max(axis=0) * 0.01, rtol=1e-6)  # metres
    # smooth shading needs normals: unit vertex normals, and their change per morph target
    assert mesh.name == g.nodes[0].name == "face"
    assert mesh.primitives[0].attributes.NORMAL is not None
    assert all("NORMAL" in t for t in mesh.primitives[0].targets)


def test_vertex_normals_point_out_of_a_closed_surface():
    from crossmap.io.gltf import vertex_normals

    # a tetrahedron around the origin: each vertex normal points away from the centre
    V = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    T = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    N = vertex_normals(V, T)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0)
    np.testing.assert_allclose(N, V / np.sqrt(3), atol=1e-12)
    np.testing.assert_array_equal(vertex_normals(np.zeros((1, 3)), np.zeros((0, 3), np.int64)), [[0, 0, 1]])


@pytest.mark.parametrize("name", CHARACTER_NAMES[:1])
def test_character_obj_to_glb_to_rig(tmp_path, name):
    rig = crossmap.load(MESHES / name)
    crossmap.save(rig, tmp_path / "c.glb")
    assert_rigs_equal(rig, crossmap.load(tmp_path / "c.glb"), atol=1e-6)


@pytest.mark.skipif(not ICT.is_dir(), reason="../shared/external/ict-facekit not present")
def test_ict_obj_to_glb_to_rig(tmp_path):
    rig = crossmap.load(ICT)
    crossmap.save(rig, tmp_path / "ict.glb")
    back = crossmap.load(tmp_path / "ict.glb")
    # cm values up to ~20: float32 keeps them within 1e-6 relative to the head's size
    assert_rigs_equal(rig, back, atol=1e-6 * max(1.0, np.abs(rig.V).max() / 10))


@settings(max_examples=25, deadline=None)
@given(n_shapes=st.integers(1, 5), nx=st.integers(5, 8), ny=st.integers(3, 6), quads=st.booleans(),
       seed=st.integers(0, 2**16), units=st.sampled_from(["mm", "cm", "m"]))
def test_round_trip_property(tmp_path_factory, n_shapes, nx, ny, quads, seed, units):
    base = grid_rig(n_shapes, nx=nx, ny=ny, quads=quads, seed=seed)
    rig = Rig(base.V, base.F, base.B, base.controls, ranges=np.tile([-1.0, 2.0], (n_shapes, 1)),
              regions=base.regions, sites=base.sites, units=units)
    d = tmp_path_factory.mktemp("gltf")
    for suffix in (".glb", ".npz", ""):
        crossmap.save(rig, d / f"r{suffix}")
        assert_rigs_equal(rig, crossmap.load(d / f"r{suffix}"), atol=1e-6)


@pytest.mark.skipif(shutil.which("node") is None or not VALIDATOR.is_dir(),
                    reason="node or the Khronos gltf-validator (installed by make test) missing")
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_khronos_validator_accepts_our_files(tmp_path, suffix):
    rig = crossmap.load(MESHES / "moss")
    crossmap.save(rig, tmp_path / f"moss{suffix}")
    script = Path(__file__).parent / "js" / "gltf_validate.js"
    env = {**os.environ, "NODE_PATH": str(VALIDATOR.parent)}
    r = subprocess.run(["node", str(script), str(tmp_path / f"moss{suffix}")], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]


def test_the_mouth_socket_is_darker_in_vertex_colours(tmp_path):
    import pygltflib

    from crossmap.io.gltf import _read_accessor

    moss = crossmap.load(MESHES / "moss")
    crossmap.save(moss, tmp_path / "moss.glb")
    gltf = pygltflib.GLTF2().load(str(tmp_path / "moss.glb"))
    colours = _read_accessor(gltf, tmp_path / "moss.glb", gltf.meshes[0].primitives[0].attributes.COLOR_0, {})
    socket = np.zeros(moss.n_verts, dtype=bool)
    socket[moss.region("mouth_socket")] = True
    assert (colours[~socket] == 1.0).all() and (colours[socket] < 0.2).all()
    crossmap.save(grid_rig(2), tmp_path / "grid.glb")   # no socket: no colours
    assert pygltflib.GLTF2().load(str(tmp_path / "grid.glb")).meshes[0].primitives[0].attributes.COLOR_0 is None
