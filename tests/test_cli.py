import subprocess
import sys

import pytest

from crossmap.cli import main

from fixtures import MESHES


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


def _run(*args, **kw):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, **kw)


def test_version_and_a_docstring_without_examples(capsys):
    from crossmap import __version__
    from crossmap.cli import parser_from_doc

    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"crossmap {__version__}"
    parser, sub = parser_from_doc("tool", "A tool.\n\nNo examples here.", "1.0")
    assert parser.epilog is None and parser.description == "A tool."


def test_os_errors_are_one_line(tmp_path):
    (tmp_path / "file").write_text("x")
    r = _run("crossmap.cli", "rig", "convert", str(MESHES / "moss"), str(tmp_path / "file" / "moss.glb"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "file/moss.glb: cannot write: the folder" in r.stderr
    r = _run("crossmap.cli", "rig", "convert", str(MESHES / "moss"), "/proc/moss.glb")
    assert r.returncode == 2 and "/proc/moss.glb: cannot write" in r.stderr and r.stderr.count("\n") == 1
    r = _run("crossmap.cli", "capture", "info", "/proc/self/nothing.c3d")
    assert r.returncode == 2 and "no such file" in r.stderr and r.stderr.count("\n") == 1


def test_sigterm_leaves_no_temporary_folder(tmp_path):
    """SIGTERM during dam corpus unwinds like Ctrl-C: no hidden .tmp folder, exit 143."""
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "dam.cli", "corpus", "--out", str(tmp_path / "c"),
                             "--takes", "100", "--quiet"], stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):
        time.sleep(0.05)
    assert any(p.name.endswith(".tmp") for p in tmp_path.iterdir()), "the corpus never started writing"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "dam: terminated" in err
    assert list(tmp_path.iterdir()) == []
