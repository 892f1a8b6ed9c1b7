"""Issue 19, bugs 3 and 5: synthesis stays inside the range a model saw in training (and the
rig's), and a model used on a rig with controls it never learned is refused unless asked for."""

from __future__ import annotations

import numpy as np
import pytest

from crossmap.core.curves import Curves
from dam.baselines.mmm import MMM
from dam.checks import clip_bounds, training_range
from dam.cli import main
from dam.model.file import load_model, save_model
from dam.phones.alignment import Alignment, write_textgrid
from dam.synthesis.request import request

from fixtures import MESHES

PHONES = ["SIL", "AA", "B", "IY"]
CONTROLS = ("jawOpen", "mouthClose")


def _takes(rng, n_takes=4, n_phones=16, fps=30.0):
    curves, aligns = [], []
    for _ in range(n_takes):
        labs = ["SIL"] + list(rng.choice(PHONES[1:], n_phones - 2)) + ["SIL"]
        d = rng.uniform(0.08, 0.2, n_phones)
        s = np.r_[0.0, np.cumsum(d)[:-1]]
        a = Alignment([(s[j], s[j] + d[j], labs[j]) for j in range(n_phones)])
        t = np.arange(int(np.floor(a.end * fps)) + 1) / fps
        target = np.array([{"SIL": 0.0, "AA": 0.9, "B": 0.05, "IY": 0.4}[p] for p in labs])
        j = np.clip(np.searchsorted(s, t, side="right") - 1, 0, n_phones - 1)
        values = np.column_stack([target[j], 1 - target[j]]) + rng.normal(0, 0.02, (len(t), 2))
        curves.append(Curves(values, CONTROLS, fps))
        aligns.append(a)
    return aligns, curves


@pytest.fixture(scope="module")
def fitted():
    aligns, curves = _takes(np.random.default_rng(3))
    return MMM().fit(aligns, curves), curves


def test_clip_bounds_intersects_the_training_and_the_rig_ranges():
    trained = np.array([[-0.1, 0.8], [0.2, 0.5], [0.0, 1.0]])
    rig = np.array([[0.0, 1.0], [0.6, 1.0], [0.0, 1.0]])
    np.testing.assert_array_equal(clip_bounds(trained, rig), [[0.0, 0.8], [0.6, 1.0], [0.0, 1.0]])
    assert clip_bounds(None, None) is None
    np.testing.assert_array_equal(clip_bounds(None, rig), rig)
    np.testing.assert_array_equal(clip_bounds(trained, None), trained)


def test_request_clips_to_the_training_range():
    a = Alignment([(0.0, 0.2, "SIL"), (0.2, 0.5, "AA"), (0.5, 0.7, "SIL")])
    req = request(a, 30.0, trained_fps=30.0, controls=CONTROLS, phones=("SIL", "AA"), counts=np.ones(2),
                  trained_range=np.array([[0.0, 0.5], [-0.2, 0.3]]))
    values = np.column_stack([np.linspace(-1, 2, len(req.times)), np.linspace(2, -1, len(req.times))])
    out = req.curves(values, CONTROLS).values
    assert out[:, 0].min() == 0.0 and out[:, 0].max() == 0.5 and out[:, 1].min() == -0.2 and out[:, 1].max() == 0.3


def test_fit_records_the_training_range_and_the_file_keeps_it(fitted, tmp_path):
    model, curves = fitted
    np.testing.assert_array_equal(model.training_range_, training_range(curves, CONTROLS))
    lo, hi = np.vstack([c.values for c in curves]).min(axis=0), np.vstack([c.values for c in curves]).max(axis=0)
    np.testing.assert_array_equal(model.training_range_, np.column_stack([lo, hi]))
    save_model(model, tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.training_range_, model.training_range_)
    aligns, _ = _takes(np.random.default_rng(8), n_takes=1, n_phones=40)
    pred = back.predict(aligns[0]).values
    assert (pred >= lo - 1e-12).all() and (pred <= hi + 1e-12).all()
    # a file written before the training range: read as None, synthesis unclipped as it was
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "training_range"}
    np.savez(tmp_path / "old.npz", **arrays)
    assert load_model(tmp_path / "old.npz").training_range_ is None


def test_synth_on_a_rig_with_controls_the_model_never_learned(fitted, tmp_path, capsys):
    model, _ = fitted
    save_model(model, tmp_path / "m.npz")
    aligns, _ = _takes(np.random.default_rng(9), n_takes=1)
    write_textgrid(aligns[0], tmp_path / "s.TextGrid")
    argv = ["synth", str(tmp_path / "m.npz"), "--textgrid", str(tmp_path / "s.TextGrid"), "--rig",
            str(MESHES / "tilly"), "--out", str(tmp_path / "s.csv")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "the model never learned 14 of --rig" in err and "mouthPucker" in err and "--allow-missing-controls" in err
    assert not (tmp_path / "s.csv").exists()
    assert main(argv + ["--allow-missing-controls"]) == 0
    assert (tmp_path / "s.csv").exists()
    # the model file is an input: never an output
    assert main(argv[:-1] + [str(tmp_path / "m.npz"), "--allow-missing-controls"]) == 2
    assert "m.npz: is the model this command reads" in capsys.readouterr().err


def test_a_folder_given_for_the_model_says_so(tmp_path, capsys):
    argv = ["synth", str(MESHES / "tilly"), "--textgrid", str(tmp_path / "s.TextGrid"), "--out", str(tmp_path / "s.csv")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "tilly: a folder is not a lip-sync model; expected a lip-sync model file (.npz)" in err, err
