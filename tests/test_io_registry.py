"""The format registry: streams and options, stdout, errors for what the OS refuses, file modes."""

import io
import os
import stat

import numpy as np
import pytest

import crossmap
from crossmap import Capture, Curves
from crossmap.errors import CrossmapError, FileAccessError
from crossmap.io import available_formats, register_format
from crossmap.io.registry import FORMATS

from fixtures import grid_rig, read_anim


def _curves():
    return Curves(np.linspace(0, 1, 12).reshape(6, 2), ["jawOpen", "mouthSmile_L"], 30)


# -- bad input first ------------------------------------------------------------------------
def test_options_are_checked_against_the_writer(tmp_path):
    with pytest.raises(CrossmapError, match="the curves-csv writer takes no option.s. colour"):
        crossmap.save(_curves(), tmp_path / "c.csv", colour="red")
    with pytest.raises(CrossmapError, match="the glb writer takes no option.s. fps; it takes: name"):
        crossmap.save(grid_rig(), tmp_path / "r.glb", fps=30)
    assert not any(tmp_path.iterdir())


def test_a_format_that_cannot_hold_the_type_says_so(tmp_path):
    with pytest.raises(CrossmapError, match="the livelink format cannot hold a Rig; it writes Curves"):
        crossmap.save(grid_rig(), tmp_path / "x.csv", format="livelink")
    with pytest.raises(CrossmapError, match="cannot save a Rig as '.csv'; writable: .*\\.glb"):
        crossmap.save(grid_rig(), tmp_path / "x.csv")
    with pytest.raises(CrossmapError, match="unknown format 'teapot'"):
        crossmap.save(_curves(), tmp_path / "x.csv", format="teapot")
    with pytest.raises(CrossmapError, match="writing to a stream needs format="):
        crossmap.save(_curves(), io.StringIO())
    with pytest.raises(CrossmapError, match="is a folder and cannot be written to a stream"):
        crossmap.save(grid_rig(), "-", format="obj-folder")


def test_save_does_not_create_missing_folders(tmp_path):
    with pytest.raises(FileAccessError, match="cannot write: the folder .*no/such does not exist"):
        crossmap.save(_curves(), tmp_path / "no" / "such" / "c.csv")
    with pytest.raises(FileAccessError, match="does not exist"):
        crossmap.save(grid_rig(), tmp_path / "no" / "rig")
    assert not (tmp_path / "no").exists()


def test_os_errors_name_the_path(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileAccessError, match="file/c.csv: cannot write: the folder .* is not a folder"):
        crossmap.save(_curves(), tmp_path / "file" / "c.csv")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(FileAccessError, match="dir.csv: cannot write: it is a folder"):
        crossmap.save(_curves(), tmp_path / "dir.csv")
    with pytest.raises(FileAccessError, match="file/x.csv: no such file"):
        crossmap.load(tmp_path / "file" / "x.csv")
    with pytest.raises(FileAccessError, match="/proc/.*: cannot write"):
        crossmap.save(_curves(), "/proc/crossmap-test.csv")
    with pytest.raises(FileAccessError, match="missing.c3d: no such file"):
        crossmap.load(tmp_path / "missing.c3d")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads and writes regardless of permissions")
def test_permission_errors_name_the_path(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    with pytest.raises(FileAccessError, match="locked/c.csv: cannot write: Permission denied"):
        crossmap.save(_curves(), locked / "c.csv")
    secret = tmp_path / "s.csv"
    crossmap.save(_curves(), secret)
    secret.chmod(0)
    with pytest.raises(FileAccessError, match="s.csv: cannot read: Permission denied"):
        crossmap.load(secret)


# -- streams, stdout, modes -----------------------------------------------------------------
def test_savers_write_to_streams_and_stdout(tmp_path, capsys):
    curves = _curves()
    text = io.StringIO()
    crossmap.save(curves, text, format="curves-csv")
    crossmap.save(curves, tmp_path / "c.csv")
    assert text.getvalue() == (tmp_path / "c.csv").read_text()
    binary = io.BytesIO()
    crossmap.save(curves, binary, format="curves-csv")  # a text format on a binary stream
    assert binary.getvalue().decode() == text.getvalue()
    crossmap.save(curves, "-", format="curves-csv")
    assert capsys.readouterr().out == text.getvalue()
    glb = io.BytesIO()
    crossmap.save(grid_rig(), glb, format="glb", name="head")
    (tmp_path / "r.glb").write_bytes(glb.getvalue())
    np.testing.assert_allclose(crossmap.load(tmp_path / "r.glb").V, grid_rig().V, atol=1e-6)


def test_register_format_adds_a_type(tmp_path):
    class Note:
        def __init__(self, text):
            self.text = text

    def save_note(note, stream, shout=False):
        stream.write(note.text.upper() if shout else note.text)

    try:
        register_format("note", [".note"], load=lambda path: Note(path.read_text()), save={Note: save_note},
                        binary=False)
        crossmap.save(Note("hi"), tmp_path / "a.note", shout=True)
        assert crossmap.load(tmp_path / "a.note").text == "HI"
        assert ".note" in available_formats()["load"]
    finally:
        FORMATS.pop("note")


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_written_files_honour_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        crossmap.save(_curves(), tmp_path / "c.csv")
        crossmap.save(grid_rig(), tmp_path / "rig")
        crossmap.save(Capture(np.zeros((2, 1, 3)), ["m"], 60), tmp_path / "m.c3d")
        assert _mode(tmp_path / "c.csv") == 0o644
        assert _mode(tmp_path / "m.c3d") == 0o644
        assert _mode(tmp_path / "rig") == 0o755 and _mode(tmp_path / "rig" / "rig.json") == 0o644
        os.umask(0o027)
        crossmap.save(_curves(), tmp_path / "d.csv")
        assert _mode(tmp_path / "d.csv") == 0o640
        (tmp_path / "c.csv").chmod(0o664)  # a replaced file keeps its own permissions
        crossmap.save(_curves(), tmp_path / "c.csv")
        assert _mode(tmp_path / "c.csv") == 0o664
    finally:
        os.umask(old)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_permission_errors_as_any_user(tmp_path, monkeypatch):
    """The same as above where the tests run as root: the OS refusal is simulated."""
    from pathlib import Path

    crossmap.save(_curves(), tmp_path / "c.csv")
    crossmap.save(grid_rig(), tmp_path / "rig")

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_text", refuse)
    with pytest.raises(FileAccessError, match="c.csv: cannot read: Permission denied"):
        crossmap.load(tmp_path / "c.csv")
    monkeypatch.setattr(Path, "iterdir", refuse)
    with pytest.raises(FileAccessError, match="rig: cannot read: Permission denied"):
        crossmap.load(tmp_path / "rig")


def test_format_time_unit_and_node_reach_every_writer(tmp_path):
    from crossmap.io import curves_options

    assert curves_options(tmp_path / "t.csv", format="livelink") == {"format": "livelink"}
    with pytest.raises(crossmap.CrossmapError, match="the node option applies to .anim, not .csv"):
        curves_options(tmp_path / "t.csv", node="face")
    c = Curves(np.linspace(0, 1, 60)[:, None], ["jawOpen"], 30.0)
    crossmap.save(c, tmp_path / "t.anim", **curves_options(tmp_path / "t.anim", time_unit="film", node="face_bs"))
    doc = read_anim((tmp_path / "t.anim").read_text())
    assert doc["header"]["timeUnit"] == "film" and "face_bs" in (tmp_path / "t.anim").read_text()
