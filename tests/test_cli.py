import json
import subprocess
import sys

import pytest

from crossmap.cli import main

from conftest import MESHES


def test_rig_info_text_and_json(capsys):
    assert main(["rig", "info", str(MESHES / "moss")]) == 0
    out = capsys.readouterr().out
    assert "n_verts            1261" in out and "jawOpen[0,1]" in out
    assert main(["rig", "info", str(MESHES / "moss"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_verts"] == 1261 and info["n_controls"] == 11 and info["n_sites"] == 40
    assert info["controls"][0] == {"name": "jawOpen", "range": [0.0, 1.0]}
    assert len(info["bounds"]["min"]) == 3


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "empty").mkdir()
    r = subprocess.run([sys.executable, "-m", "crossmap.cli", "rig", "info", str(tmp_path / "empty")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "empty rig folder" in r.stderr
    assert "Traceback" not in r.stderr


def test_characters_command_builds_one(tmp_path, capsys):
    assert main(["characters", "--out", str(tmp_path), "--only", "moss", "--no-preview"]) == 0
    assert (tmp_path / "moss" / "rig.json").is_file()
    assert "moss: 1261 vertices" in capsys.readouterr().out


def test_help_shows_examples(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "crossmap rig info meshes/actor" in capsys.readouterr().out


def test_capture_info_on_a_rig_says_so(capsys):
    assert main(["capture", "info", str(MESHES / "moss")]) == 2
    err = capsys.readouterr().err
    assert "holds a Rig, expected a Capture or Curves" in err and err.count("\n") == 1
