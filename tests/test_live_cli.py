"""``dam live`` (dam.live.cli): bad input exits 2 with one line, a recording streamed to a file with
its latency printed, and the page, OSC and Live Link served from the command line."""

import json
import socket
import threading
import warnings

import pytest

import crossmap
from crossmap.core.curves import Curves
from dam.cli import main
from dam.examples import recorded_sentence
from dam.live.outputs import read_livelink_packet
from dam.model.dam import DAM
from dam.show.page import MODEL_VIEWER_ENV

from fixtures import lip_model

WAV, TEXT = recorded_sentence()
TRANSCRIPT = WAV.with_suffix(".txt")


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    est = DAM()
    est.model_ = lip_model(17, controls=("jawOpen", "mouthClose", "mouthPucker", "mouthFunnel"))
    est.controls_ = est.model_.controls
    path = tmp_path_factory.mktemp("live") / "m.dam.npz"
    crossmap.save(est, path)
    return path


def test_cli_bad_input_exits_2_with_one_line(model_file, tmp_path, capsys):
    cases = [
        (["--mic", "--realtime"], "--realtime goes with --audio"),
        (["--audio", str(WAV), "--osc", "nohost"], "--osc 'nohost': expected HOST:PORT"),
        (["--audio", str(WAV), "--lookahead", "-5"], "--lookahead must be >= 0 ms"),
        (["--audio", str(tmp_path / "none.wav")], "audio file not found"),
    ]
    for extra, message in cases:
        assert main(["live", str(model_file), *extra, "--out", str(tmp_path / "o.csv")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert main(["live", str(model_file), "--audio", str(WAV), "--out", str(tmp_path / "no" / "o.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_streams_a_recording_to_a_file_and_prints_latency(model_file, tmp_path, capsys):
    out = tmp_path / "live.csv"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["live", str(model_file), "--audio", str(WAV), "--transcript", str(TRANSCRIPT),
                     "--lookahead", "120", "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    curves = crossmap.load(out)
    assert isinstance(curves, Curves) and curves.n_frames == summary["n_frames"] == int(5.165 * 60) + 1
    assert summary["lookahead_ms"] == 120 and summary["latency_clock"] == "audio" and summary["source"] == "transcript"
    assert 100 <= summary["latency_ms"]["p50"] <= summary["latency_ms"]["p95"] <= 140
    assert 0 < summary["real_time_factor"] < 1 and summary["words"][:2] == ["mister", "dashwood"]


def _free_port(kind=socket.SOCK_STREAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_cli_serves_the_page_and_sends_osc_and_live_link(model_file, tmp_path, monkeypatch):
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import ThreadingOSCUDPServer
    from websockets.sync.client import connect

    monkeypatch.setenv(MODEL_VIEWER_ENV, __file__)        # any script will do: the page is not opened here
    got = []
    d = Dispatcher()
    d.set_default_handler(lambda address, *values: got.append(address))
    osc = ThreadingOSCUDPServer(("127.0.0.1", 0), d)
    threading.Thread(target=osc.serve_forever, daemon=True).start()
    unreal = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    unreal.bind(("127.0.0.1", 0))
    # without --realtime the command streams as fast as it synthesizes: a burst of a datagram per
    # frame that the default receive buffer (about 200 datagrams) dropped a few of on a loaded machine;
    # the kernel caps the request at net.core.rmem_max (4 MiB here, 208 kB on a stock kernel)
    for sock in (osc.socket, unreal):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 23)
    unreal.settimeout(0.5)
    packets, done = [], threading.Event()

    def receive():                                        # as Unreal does, while the frames come (UDP drops a backlog)
        while True:
            try:
                packets.append(read_livelink_packet(unreal.recv(2048)))
            except socket.timeout:
                if done.is_set():
                    return

    listener = threading.Thread(target=receive)
    listener.start()
    port, out, codes = _free_port(), tmp_path / "served.csv", []
    argv = ["live", str(model_file), "--audio", str(WAV), "--transcript", str(TRANSCRIPT),
            "--serve", str(port), "--rig", "moss", "--osc", f"127.0.0.1:{osc.server_address[1]}",
            "--livelink", f"127.0.0.1:{unreal.getsockname()[1]}", "--out", str(out)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = threading.Thread(target=lambda: codes.append(main(argv)))
        run.start()
        for _ in range(100):                              # the command waits for the page before it starts
            try:
                ws = connect(f"ws://127.0.0.1:{port}/ws")
                break
            except OSError:
                threading.Event().wait(0.1)
        with ws:
            messages = []
            while True:
                try:
                    messages.append(json.loads(ws.recv(timeout=10)))
                except Exception:
                    break
        run.join(60)
    done.set()
    listener.join()
    osc.shutdown()
    unreal.close()
    n = crossmap.load(out).n_frames
    assert codes == [0] and messages[0]["type"] == "hello" and [m["i"] for m in messages[1:]] == list(range(n))
    assert len(packets) == n and got.count("/jawOpen") == n
