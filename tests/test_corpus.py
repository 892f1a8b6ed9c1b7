"""Reading a corpus folder and its key faces back: schema checks first, then what a small corpus holds."""

import json
import shutil

import numpy as np
import pytest

import crossmap
from crossmap.errors import FileAccessError, FormatError
from crossmap.io.keys import KeyFaces, read_keys
from dam.cli import main as dam_main
from dam.corpus import read_corpus


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus") / "c"
    assert dam_main(["corpus", "--out", str(out), "--takes", "3", "--character", "moss", "--quiet"]) == 0
    return out


def _copy(corpus, tmp_path):
    shutil.copytree(corpus, tmp_path / "c")
    return tmp_path / "c"


def _edit_manifest(folder, **changes):
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    for k, v in changes.items():
        if v is None:
            manifest.pop(k, None)
        else:
            manifest[k] = v
    path.write_text(json.dumps(manifest))


# -- bad input ------------------------------------------------------------------------------
def test_not_a_corpus(tmp_path):
    with pytest.raises(FileAccessError, match="nowhere: no such file"):
        read_corpus(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FormatError, match="empty: not a corpus folder: no manifest.json"):
        read_corpus(tmp_path / "empty")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "manifest.json").write_text("{train: oops")
    with pytest.raises(FormatError, match="manifest.json: invalid JSON"):
        read_corpus(tmp_path / "bad")


@pytest.mark.parametrize("changes, message", [
    ({"train": None}, "'train' must be a list of take ids"),
    ({"test": "take002"}, "'test' must be a list of take ids"),
    ({"train": ["take000", "take000"]}, "'train' lists takes twice: take000"),
    ({"test": ["take000"]}, "takes in both train and test: take000"),
    ({"format_version": 99}, "format_version 99 is newer than this reader knows"),
    ({"fps": -3}, "fps must be a positive number"),
    ({"controls": "jawOpen"}, "controls must be a list"),
    ({"train": ["take000", "ghost"]}, "takes listed without their files: takes/ghost.truth.csv, takes/ghost.TextGrid"),
])
def test_bad_manifests_name_the_file(corpus, tmp_path, changes, message):
    folder = _copy(corpus, tmp_path)
    _edit_manifest(folder, **changes)
    with pytest.raises(FormatError, match="manifest.json: " + message.replace("(", r"\(")):
        read_corpus(folder)


def _with_lost_frames(corpus, tmp_path, runs):
    """The corpus with its truth curves copied as measured ones, and ``runs`` lost in take000."""
    folder = _copy(corpus, tmp_path)
    for path in (folder / "takes").glob("*.truth.csv"):
        shutil.copy(path, path.with_name(path.name.replace(".truth.csv", ".measured.csv")))
    takes = json.loads((folder / "manifest.json").read_text())["takes"]
    for entry in takes:
        entry["lost_frames"] = runs if entry["id"] == "take000" else []
    _edit_manifest(folder, measured={"curves": ".measured.csv"}, takes=takes)
    return folder


@pytest.mark.parametrize("runs, message", [
    ([[5, 3]], r"take take000: lost_frames must be increasing, disjoint \[first, last\] frame pairs, "
               r"got \[\[5, 3\]\]"),
    ([[8, 9], [2, 3]], "take take000: lost_frames must be increasing"),
    ([[0, 5], [4, 8]], "take take000: lost_frames must be increasing"),       # overlapping
    ([[0, 99999], [1, 2]], "take take000: lost_frames must be increasing"),   # an earlier run ends later
    ([[1.5, 3]], "take take000: lost_frames must be increasing"),
    ([[0, 99999]], "take take000: lost_frames reach frame 99999, but take000.measured.csv has"),
])
def test_bad_lost_frames_name_the_manifest_and_the_take(corpus, tmp_path, runs, message):
    folder = _with_lost_frames(corpus, tmp_path, runs)
    with pytest.raises(FormatError, match="manifest.json: " + message):
        read_corpus(folder, curves=".measured.csv").pairs("train", gaps=True)


def test_lost_frames_may_reach_the_last_frame_but_not_beyond(corpus, tmp_path):
    n = read_corpus(corpus).pairs("train")[0][1].n_frames
    (_, curves), *_ = read_corpus(_with_lost_frames(corpus, tmp_path / "a", [[n - 2, n - 1]]),
                                  curves=".measured.csv").pairs("train", gaps=True)
    assert np.isnan(curves.values[-2:]).all() and not np.isnan(curves.values[:-2]).any()
    with pytest.raises(FormatError, match=f"lost_frames reach frame {n}, but take000.measured.csv has {n} frames"):
        read_corpus(_with_lost_frames(corpus, tmp_path / "b", [[n - 2, n]]), curves=".measured.csv").pairs(
            "train", gaps=True)


def test_missing_files_and_mismatches_are_found(corpus, tmp_path):
    folder = _copy(corpus, tmp_path)
    (folder / "takes" / "take001.TextGrid").unlink()
    with pytest.raises(FormatError, match="without their files: takes/take001.TextGrid"):
        read_corpus(folder)
    read_corpus(folder, require=("curves",))  # phones not needed: fine
    with pytest.raises(FormatError, match="take001.retarget.csv"):
        read_corpus(folder, curves=".retarget.csv", require=("curves",))
    _edit_manifest(folder, fps=30)
    take = read_corpus(folder, require=()).takes["take000"]
    with pytest.raises(FormatError, match="take000.truth.csv: 60 fps, but the manifest says 30"):
        take.curves
    with pytest.raises(FormatError, match="take000.c3d: 60 fps, but the manifest says 30"):
        take.capture
    _edit_manifest(folder, fps=60, controls=["jawOpen"])
    with pytest.raises(FormatError, match="take000.truth.csv: controls .* differ from the manifest's jawOpen"):
        read_corpus(folder, require=()).takes["take000"].curves


def test_a_corpus_made_elsewhere_needs_only_its_split(corpus, tmp_path):
    folder = _copy(corpus, tmp_path)
    (folder / "manifest.json").write_text(json.dumps({"train": ["take000", "take001"], "test": ["take002"]}))
    c = read_corpus(folder)
    assert c.fps is None and c.controls is None
    assert [t.id for t in c.split("train")] == ["take000", "take001"]
    with pytest.raises(FormatError, match="no split 'dev'"):
        c.split("dev")


@pytest.mark.parametrize("data, message", [
    ("[1, 2]", "expected a JSON object"),
    ('{"neutral": [0, 5]}', "a key-face file needs 'neutral' and a 'controls' object"),
    ('{"format": "rig", "neutral": 0, "controls": {}}', "format is 'rig'"),
    ('{"format_version": 7, "neutral": 0, "controls": {}}', "format_version 7 is newer than this reader knows"),
    ('{"neutral": [5, 2], "controls": {}}', r"neutral range \[5, 2\] must satisfy"),
    ('{"neutral": 0, "controls": {"jawOpen": "20"}}', "controls.jawOpen must be a frame number or"),
    ('{"neutral": 0, "controls": {"jawOpen": [1.5, 3]}}', "controls.jawOpen must be"),
    ('{"neutral": 0, "controls": {}, "fps": 0}', "fps must be a positive number"),
    ("{oops", "invalid JSON"),
])
def test_bad_key_files(tmp_path, data, message):
    (tmp_path / "keys.json").write_text(data)
    with pytest.raises(FormatError, match="keys.json: " + message):
        read_keys(tmp_path / "keys.json")


def test_key_faces_are_checked_against_capture_and_rig():
    keys = KeyFaces((0, 9), {"jawOpen": (10, 19), "wink": (20, 29)})
    with pytest.raises(crossmap.CrossmapError, match="controls the rig lacks: wink"):
        keys.check(30, ["jawOpen"])
    with pytest.raises(crossmap.CrossmapError, match=r"past the capture's end \(frame 24\): wink"):
        keys.check(25, ["jawOpen", "wink"])
    keys.check(30, ["jawOpen", "wink"])


# -- what a corpus holds --------------------------------------------------------------------
def test_read_the_corpus_dam_corpus_wrote(corpus):
    c = read_corpus(corpus, require=("capture", "curves", "alignment"))
    moss = crossmap.load(crossmap.characters.committed_meshes() / "moss")
    assert c.fps == 60 and c.controls == moss.controls
    assert c.train == ("take000", "take001") and c.test == ("take002",)
    take = c.takes["take002"]
    assert take.split == "test"
    cap, curves, alignment = take.capture, take.curves, take.alignment
    assert cap.n_frames == curves.n_frames and abs(alignment.end - curves.duration) < 2 / 60
    keys = c.keys
    assert list(keys.controls) == list(moss.controls) and keys.capture == "keys.c3d" and keys.fps == 60
    kcap = crossmap.load(corpus / keys.capture)
    keys.check(kcap.n_frames, moss.controls)
    assert keys.frame("jawOpen") == sum(keys.controls["jawOpen"]) // 2


def test_lost_frames_become_gaps_in_the_measured_curves_only(corpus, tmp_path):
    """Where the capture lost the face, the measured curves are a guess: with ``gaps`` those frames
    are NaN (the estimators mask them); the truth curves, and the measured ones without ``gaps``,
    are read as written."""
    folder = _with_lost_frames(corpus, tmp_path, [[2, 4], [10, 10]])
    measured = read_corpus(folder, curves=".measured.csv")
    assert measured.split("train")[0].id == "take000"
    gapped = measured.pairs("train", gaps=True)
    as_written = measured.pairs("train")
    lost = np.zeros(gapped[0][1].n_frames, bool)
    lost[[2, 3, 4, 10]] = True
    np.testing.assert_array_equal(np.isnan(gapped[0][1].values).all(axis=1), lost)
    assert not np.isnan(gapped[0][1].values[~lost]).any()
    np.testing.assert_array_equal(gapped[0][1].values[~lost], as_written[0][1].values[~lost])
    assert not any(np.isnan(c.values).any() for _, c in as_written + gapped[1:])
    assert not any(np.isnan(c.values).any() for _, c in read_corpus(folder).pairs("train", gaps=True))


def _blank(path, control, frames):
    """Leave the values of ``control`` at ``frames`` empty in a curves CSV; returns its header."""
    rows = path.read_text().splitlines()
    header = rows[0].split(",")
    for f in frames:
        cells = rows[f + 1].split(",")
        cells[header.index(control)] = ""
        rows[f + 1] = ",".join(cells)
    path.write_text("\n".join(rows) + "\n")
    return header


def test_values_missing_from_a_curves_csv_are_gaps_where_they_are_missing(corpus, tmp_path):
    """A tracker's export with empty cells: training reads them as NaN gaps in those cells, with the
    manifest's lost frames (the curves are its measured ones), the rest as written; curves read to
    score against must be whole, so without ``gaps`` the file is refused."""
    folder = _with_lost_frames(corpus, tmp_path, [[10, 10]])
    _blank(folder / "takes" / "take000.measured.csv", "jawOpen", [2, 3])
    measured = read_corpus(folder, curves=".measured.csv")
    (_, gapped), *_ = measured.pairs("train", gaps=True)
    (_, written), *_ = read_corpus(folder).pairs("train")
    holes = np.isnan(gapped.values)
    expect = np.zeros_like(holes)
    expect[[2, 3], gapped.controls.index("jawOpen")] = True
    expect[10] = True
    np.testing.assert_array_equal(holes, expect)
    np.testing.assert_array_equal(gapped.values[~holes], written.values[~holes])
    with pytest.raises(FormatError, match=r"take000.measured.csv: values missing \(left empty or nan\) in jawOpen"):
        measured.pairs("train")
    from dam.baselines.phone_mean import PhoneMean
    pairs = measured.pairs("train", gaps=True)
    assert np.isfinite(PhoneMean().fit(*map(list, zip(*pairs))).predict(pairs[0][0]).values).all()


def test_gaps_follow_their_control_when_a_take_orders_its_columns_differently(corpus, tmp_path):
    folder = _copy(corpus, tmp_path)
    _edit_manifest(folder, controls=None)
    path = folder / "takes" / "take001.truth.csv"
    rows = [r.split(",") for r in path.read_text().splitlines()]
    path.write_text("\n".join(",".join([r[0]] + r[1:][::-1]) for r in rows) + "\n")   # columns reversed
    _blank(path, "jawOpen", [4])
    first, second = (c for _, c in read_corpus(folder).pairs("train", gaps=True)[:2])
    assert second.controls == first.controls
    assert np.flatnonzero(np.isnan(second.values).any(axis=0)).tolist() == [first.controls.index("jawOpen")]
    assert np.isnan(second.values[4, first.controls.index("jawOpen")])


def test_keys_round_trip_and_legacy_files(tmp_path):
    keys = KeyFaces((0, 19), {"jawOpen": (20, 39), "mouthClose": (40, 40)}, capture="k.c3d", fps=30.0)
    crossmap.save(keys, tmp_path / "keys.json")
    assert crossmap.load(tmp_path / "keys.json") == keys
    # keys.json as the first dam corpus wrote it: no format name or version
    legacy = {"fps": 60.0, "neutral": [0, 19], "controls": {"jawOpen": [20, 39]}, "frames": {"jawOpen": 29}}
    (tmp_path / "old.json").write_text(json.dumps(legacy))
    assert read_keys(tmp_path / "old.json") == KeyFaces((0, 19), {"jawOpen": (20, 39)}, None, 60.0)


def test_label_swaps_are_recorded_in_the_manifest(tmp_path):
    out = tmp_path / "swaps"
    assert dam_main(["corpus", "--out", str(out), "--takes", "4", "--character", "moss", "--label-swaps", "1",
                     "--quiet"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["label_swaps"] == 1
    checked = 0
    for entry in manifest["takes"]:
        (swap,) = entry["label_swaps"]
        first, last = swap["frames"]
        cap = crossmap.load(out / "takes" / f"{entry['id']}.c3d")
        assert 0 <= first <= last < cap.n_frames
        a, b = (cap.index(label) for label in swap["markers"])
        # at the fault's first frame, marker a jumps to where b just was (and back after the last)
        edges = [(first, first - 1)] if first > 0 else []
        edges += [(last + 1, last)] if last + 1 < cap.n_frames else []
        for inside, outside in edges:
            to_b = np.linalg.norm(cap.points[inside, a] - cap.points[outside, b])
            to_a = np.linalg.norm(cap.points[inside, a] - cap.points[outside, a])
            if np.isfinite(to_a) and np.isfinite(to_b):
                assert to_b < to_a, (entry["id"], swap)
                checked += 1
    assert checked >= 3
