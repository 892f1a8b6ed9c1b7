"""Animated glTF: the rig's morph targets plus one LINEAR weights channel, read back with pygltflib
and checked by the Khronos validator."""

import json
import os
import subprocess

import shutil

import numpy as np
import pytest

import crossmap
from crossmap import Curves
from crossmap.errors import CrossmapError

from fixtures import grid_rig, MESHES, read_animation, VALIDATOR


def _curves(rig, names=None, n=45, fps=30.0, start=0.0):
    names = list(rig.controls[::2] if names is None else names)
    t = start + np.arange(n) / fps
    W = np.column_stack([np.clip(np.sin((k + 1) * 2.1 * t), 0, 1) for k in range(len(names))])
    return Curves(W, names, fps, start)


# -- bad input ------------------------------------------------------------------------------
def test_controls_the_rig_lacks_are_named_and_nothing_is_written(tmp_path):
    rig = grid_rig(3)
    out = tmp_path / "take.glb"
    crossmap.save(_curves(rig), out, rig=rig)
    before = out.read_bytes()
    bad = Curves(np.zeros((4, 3)), ["shape0", "jawOpen", "cheekPuff"], 30)
    with pytest.raises(CrossmapError, match="curves name controls the rig lacks: jawOpen, cheekPuff; "
                                            "the rig's controls: shape0, shape1, shape2"):
        crossmap.save(bad, out, rig=rig)
    assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["take.glb"]


def test_bad_input(tmp_path):
    rig = grid_rig(3)
    with pytest.raises(CrossmapError, match="the glb writer needs the option.s. rig"):
        crossmap.save(_curves(rig), tmp_path / "a.glb")
    with pytest.raises(CrossmapError, match="rig= must be a crossmap.Rig, got str"):
        crossmap.save(_curves(rig), tmp_path / "a.glb", rig="meshes/moss")
    with pytest.raises(CrossmapError, match="glb: the curves are empty .0 frames"):
        crossmap.save(Curves(np.zeros((0, 1)), ["shape0"], 30), tmp_path / "a.glb", rig=rig)
    with pytest.raises(CrossmapError, match="glTF key times must be >= 0"):
        crossmap.save(_curves(rig, start=-1.0), tmp_path / "a.glb", rig=rig)
    with pytest.raises(CrossmapError, match="not strictly increasing in float32"):
        crossmap.save(_curves(rig, fps=1000.0, start=1e5), tmp_path / "a.glb", rig=rig)
    with pytest.raises(CrossmapError, match="cannot save a Curves as '.fbx'; writable: .*\\.anim.*\\.glb"):
        crossmap.save(_curves(rig), tmp_path / "a.fbx", rig=rig)
    assert not any(tmp_path.iterdir())


# -- what is written ------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_weights_are_the_curves_in_target_order_zero_filled(tmp_path, suffix):
    rig = grid_rig(4)
    curves = _curves(rig, names=["shape3", "shape1"], start=0.5)
    crossmap.save(curves, tmp_path / f"take{suffix}", rig=rig)
    times, W, g = read_animation(tmp_path / f"take{suffix}")
    assert g.meshes[0].extras["targetNames"] == list(rig.controls)
    np.testing.assert_allclose(times, curves.times, rtol=0, atol=1e-6)
    np.testing.assert_allclose(W[:, 3], curves["shape3"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(W[:, 1], curves["shape1"], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(W[:, [0, 2]], 0)
    # the mesh is still the rig
    back = crossmap.load(tmp_path / f"take{suffix}")
    np.testing.assert_allclose(back.V, rig.V, atol=1e-6)


def test_reduce_shares_one_key_set_within_tolerance(tmp_path):
    rig = grid_rig(3)
    curves = _curves(rig, n=120)
    crossmap.save(curves, tmp_path / "r.glb", rig=rig, reduce=1e-3)
    times, W, _ = read_animation(tmp_path / "r.glb")
    assert 2 <= len(times) < curves.n_frames
    for name in curves.controls:
        k = rig.index(name)
        assert np.abs(np.interp(curves.times, times, W[:, k]) - curves[name]).max() <= 1e-3 + 1e-6


@pytest.mark.skipif(shutil.which("node") is None or not VALIDATOR.is_dir(),
                    reason="node or the Khronos gltf-validator (installed by make test) missing")
@pytest.mark.parametrize("suffix,options", [(".glb", {}), (".gltf", {}), (".glb", {"reduce": 1e-3})])
def test_khronos_validator_accepts_animated_files(tmp_path, suffix, options):
    rig = crossmap.load(MESHES / "moss")
    out = tmp_path / f"moss{suffix}"
    crossmap.save(_curves(rig, n=90), out, rig=rig, **options)
    script = os.path.join(os.path.dirname(__file__), "js", "gltf_validate.js")
    r = subprocess.run(["node", script, str(out)], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "NODE_PATH": str(VALIDATOR.parent)})
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]
