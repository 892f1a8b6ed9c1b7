"""Model files: round trips through crossmap.load/save for every method, and their bad-file errors."""

import json
import zipfile

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.base import clone

import crossmap
from crossmap.errors import FormatError
from dam.baselines.mmm import MMM
from dam.baselines.cohen_massaro import CohenMassaro
from dam.errors import DamError
from dam.model.dam import DAM
from dam.model.file import MODEL_FORMAT_VERSION, load_model, save_model
from dam.checks import check_controls

from fixtures import grid_rig, known_dam


@pytest.fixture(scope="module")
def takes():
    curves, aligns, *_ = known_dam(np.random.default_rng(0), n_takes=6)
    return curves, aligns


@pytest.fixture(scope="module")
def fitted(takes):
    curves, aligns = takes
    return {"dam": DAM(max_modes=1, max_iter=5).fit(aligns, curves),
            "cohen_massaro": CohenMassaro(max_nfev=3).fit(aligns, curves),
            "mmm": MMM(lambdas=(1e-4, 1e-2)).fit(aligns, curves)}


def _rewrite(src, dst, meta_change=None, drop=None, arrays=None):
    """Copy an NPZ file, editing its JSON header and arrays."""
    with np.load(src, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data.pop("meta")))
    if meta_change:
        meta_change(meta)
    for k in drop or ():
        data.pop(k)
    data.update(arrays or {})
    np.savez(dst, meta=np.array(json.dumps(meta)), **data)


# --- bad files -------------------------------------------------------------------------------

def test_unfitted_models_are_not_saved(tmp_path):
    with pytest.raises(NotFittedError, match="This DAM instance is not fitted yet"):
        save_model(DAM(), tmp_path / "m.npz")
    with pytest.raises(NotFittedError, match="This MMM instance is not fitted yet"):
        crossmap.save(MMM(), tmp_path / "m.npz")
    with pytest.raises(NotFittedError):
        DAM().predict([(0, 1, "AA")])
    assert not (tmp_path / "m.npz").exists()


def test_corrupt_truncated_and_foreign_files(tmp_path, fitted):
    good = tmp_path / "good.npz"
    save_model(fitted["dam"], good)
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(FormatError, match="junk.npz: not a readable NPZ"):
        load_model(tmp_path / "junk.npz")
    (tmp_path / "cut.npz").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(FormatError, match="cut.npz"):
        load_model(tmp_path / "cut.npz")
    crossmap.save(crossmap.Curves(np.zeros((3, 1)), ["a"], 30.0), tmp_path / "curves.npz")
    with pytest.raises(FormatError, match="holds a Curves, expected a lip-sync model"):
        load_model(tmp_path / "curves.npz")


def test_newer_versions_missing_and_malformed_arrays(tmp_path, fitted):
    good = tmp_path / "good.npz"
    save_model(fitted["dam"], good)

    def newer(meta):
        meta["model_format_version"] = MODEL_FORMAT_VERSION + 1

    _rewrite(good, tmp_path / "new.npz", newer)
    with pytest.raises(FormatError, match=f"model_format_version {MODEL_FORMAT_VERSION + 1} is newer than this dam"):
        load_model(tmp_path / "new.npz")
    _rewrite(good, tmp_path / "nosigma.npz", drop=["sigma"])
    with pytest.raises(FormatError, match="lacks the array 'sigma'"):
        load_model(tmp_path / "nosigma.npz")
    _rewrite(good, tmp_path / "shape.npz", arrays={"sigma": np.ones((2, 2))})
    with pytest.raises(FormatError, match="sigma must have shape"):
        load_model(tmp_path / "shape.npz")
    _rewrite(good, tmp_path / "neg.npz", arrays={"sigma": -np.ones((5, 2))})
    with pytest.raises(FormatError, match="sigma > 0"):
        load_model(tmp_path / "neg.npz")
    _rewrite(good, tmp_path / "nofps.npz", lambda m: m.pop("fps"))
    with pytest.raises(FormatError, match="model header lacks 'fps'"):
        load_model(tmp_path / "nofps.npz")
    _rewrite(good, tmp_path / "phones.npz", lambda m: m.update(phones=["AA", "XX", "B", "IY", "S"]))
    with pytest.raises(FormatError, match="phones must be unique ARPAbet"):
        load_model(tmp_path / "phones.npz")
    _rewrite(good, tmp_path / "range.npz", arrays={"training_range": np.array([[1.0, 0.0], [0.0, 1.0]])})
    with pytest.raises(FormatError, match="training_range must be"):
        load_model(tmp_path / "range.npz")
    cm = tmp_path / "cm.npz"
    save_model(fitted["cohen_massaro"], cm)
    _rewrite(cm, tmp_path / "cm_bad.npz", arrays={"target": np.full((5, 2), np.nan)})
    with pytest.raises(FormatError, match="target must be finite"):
        load_model(tmp_path / "cm_bad.npz")


def test_controls_must_match_the_target(fitted):
    check_controls(fitted["dam"], ["y", "x"])
    with pytest.raises(DamError, match="the model lacks z, the target lacks y"):
        check_controls(fitted["dam"], ["x", "z"])
    with pytest.raises(DamError, match="not in the rig"):
        fitted["mmm"].predict([(0.0, 0.5, "AA"), (0.5, 1.0, "B")], rig=grid_rig(2))


# --- round trips -----------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["dam", "cohen_massaro", "mmm"])
def test_round_trip_predicts_the_same(tmp_path, fitted, takes, method):
    est = fitted[method]
    path = tmp_path / f"{method}.npz"
    crossmap.save(est, path)
    with zipfile.ZipFile(path) as z:                 # numeric arrays and one JSON string: no pickles
        assert all(n.endswith(".npy") for n in z.namelist())
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        assert all(z[k].dtype != object for k in z.files)
    assert meta["kind"] == method and meta["model_format_version"] == MODEL_FORMAT_VERSION
    assert meta["controls"] == ["x", "y"] and meta["fps"] == 60.0 and "params" in meta
    back = crossmap.load(path)
    assert type(back) is type(est) and back.get_params() == est.get_params()
    a = takes[1][0]
    np.testing.assert_array_equal(back.predict(a).values, est.predict(a).values)
    clone(back)                                       # still a well-formed scikit-learn estimator


def test_dam_header_records_training(tmp_path, fitted):
    path = tmp_path / "m.npz"
    save_model(fitted["dam"], path)
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
    assert meta["phones"] == ["AA", "B", "IY", "S", "SIL"]
    assert meta["settings"]["degree"] == 3 and meta["settings"]["w_c"] == 1000.0
    assert set(meta["training"]["rmse"]) == {"x", "y"} and meta["training"]["n_takes"] == 6


def test_a_version_1_file_is_still_read(tmp_path, fitted, takes):
    """Version 1 had no training_range, no shrinkage and no prior on sigma: it loads, trained unshrunk
    and unregularized, and synthesizes without the range clip."""
    good, old = tmp_path / "good.npz", tmp_path / "v1.npz"
    save_model(fitted["dam"], good)

    def v1(meta):
        meta["model_format_version"] = 1
        for key in ("shrink_level", "shrink_shape", "sigma_prior", "kappa", "silence_weight", "cv_folds"):
            meta["settings"].pop(key)
            meta["params"].pop(key)
        meta["training"].pop("selection", None)

    _rewrite(good, old, v1, drop=["training_range"])
    back = load_model(old)
    assert back.training_range_ is None
    assert {k: back.model_.settings[k] for k in ("shrink_level", "shrink_shape", "sigma_prior")} == dict.fromkeys(
        ("shrink_level", "shrink_shape", "sigma_prior"), 0.0)
    a = takes[1][0]
    lo, hi = fitted["dam"].training_range_.T
    unclipped, clipped = back.predict(a).values, fitted["dam"].predict(a).values
    np.testing.assert_allclose(np.clip(unclipped, lo, hi), clipped)
    assert (clipped >= lo).all() and (clipped <= hi).all()


def test_the_header_and_dam_info_give_the_cross_validated_choices(tmp_path, fitted):
    from crossmap.describe import describe

    path = tmp_path / "m.npz"
    save_model(fitted["dam"], path)
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
    chosen = meta["training"]["selection"]
    assert set(chosen) == {"x", "y"}
    for v in chosen.values():
        assert v["folds"] == 5 and v["cv_rmse"] <= min(v["cv_rmse_unshrunk"], v["cv_rmse_flat_means"]) + 1e-12
    refits = meta["training"]["refit_cv"]
    # the chosen pair is refitted too when it was not in the round (the weaker prior with timebase 1);
    # the chosen one is synthesized from phones re-estimated with each boundary error too, and with
    # the closure at the boundary error chosen
    [closed] = [k for k in refits if k.endswith(", closure")]
    assert set(refits) - {"sigma_prior 100, timebase 1", closed} \
        - {k for k in refits if k.endswith(", boundary_error 0.02")} \
        == {"sigma_prior 10", "sigma_prior 100", "sigma_prior 10, timebase 1"}
    [moved] = [k for k in refits if k.endswith(", boundary_error 0.02")]
    base = moved.removesuffix(", boundary_error 0.02")
    assert meta["settings"]["boundary_error"] == (0.02 if refits[moved] < refits[base] else 0.0)
    assert meta["params"]["boundary_error"] is None
    without = closed.removesuffix(", closure")
    assert (without == moved) == (meta["settings"]["boundary_error"] == 0.02)
    assert meta["settings"]["closure"] == (True if refits[closed] < refits[without] else "rig")
    assert meta["params"]["closure"] is None
    assert meta["settings"]["timebase"] in (0.5, 1.0) and meta["params"]["timebase"] is None
    info = describe(load_model(path))
    assert info["kind"] == "dam" and "CV RMSE" in info["selection"]["x"]
    assert info["refit_cv"] == {k: round(v, 5) for k, v in refits.items()}


def test_dam_info_prints_a_models_choices(tmp_path, fitted, capsys):
    from dam.cli import main

    path = tmp_path / "m.npz"
    save_model(fitted["dam"], path)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "selection" in out and "CV RMSE" in out and "sigma_prior" in out
