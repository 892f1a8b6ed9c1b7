"""Live lip-sync (dam.live): bad input first, then streaming against offline synthesis, the
recognizer on the committed recording, the outputs (OSC, Live Link, WebSocket) received on
localhost, and the command line."""

import json
import socket
import threading
import warnings

import numpy as np
import pytest

import crossmap
from crossmap.curves import Curves
from dam.alignment import Alignment
from dam.cli import main
from dam.errors import DamError
from dam.live import RecognizedPhones, ScriptedPhones, StreamingSynth, stream_alignment, stream_audio
from dam.live.outputs import (CurvesRecorder, LiveLinkSender, OscSender, arkit_matrix, livelink_packet, parse_address,
                              read_livelink_packet)
from dam.live.phones import ChunkError, PhoneUpdate, pcm_chunk
from dam.live.session import MalformedChunkWarning, file_chunks
from dam.live.synth import Frames
from dam.model import DAM, DamModel
from dam.phones import PHONES, SIL
from dam.synth import synthesize
from dam.transcript import normalize_transcript

from conftest import ROOT
from test_synth import _alignment, random_model

SPEECH = ROOT / "tests" / "data" / "speech"
WAV, TEXT = SPEECH / "dashwood.wav", (SPEECH / "dashwood.txt").read_text()
LIPS = ("jawOpen", "mouthClose", "mouthPucker", "mouthSmile_L", "mouthPress")
LABELS = ["SIL", "AA", "B", "IY", "S", "T", "AA", "SIL", "B", "IY", "S", "SIL"]


def lip_model(seed=0, phones=PHONES, controls=LIPS, **kw):
    """A random DAM over every phone with ARKit-named controls (the outputs map them)."""
    m = random_model(np.random.default_rng(seed), phones=phones, K=len(controls), **kw)
    return DamModel(controls=controls, phones=m.phones, n_modes=m.n_modes, coef=m.coef, sigma=m.sigma,
                    context_cost=m.context_cost, counts=m.counts, fps=m.fps, settings=m.settings)


def collect(frames_list):
    idx = np.concatenate([f.indices for f in frames_list])
    return idx, np.concatenate([f.values for f in frames_list])


def play(model, alignment, lookahead, step=0.01, reveal=0.0):
    """Stream ``alignment`` by hand; returns (indices, values, audio time of each frame's emission)."""
    source, synth = ScriptedPhones(alignment, reveal=reveal), StreamingSynth(model, lookahead=lookahead)
    out, when = [], []
    t = 0.0
    while t < alignment.end - 1e-12:
        t = min(t + step, alignment.end)
        f = synth.push(source.advance(t))
        out.append(f)
        when += [t] * len(f)
    for f in (synth.push(source.finish()), synth.finish()):
        out.append(f)
        when += [alignment.end] * len(f)
    return (*collect(out), np.array(when))


# ---------------------------------------------------------------------------------------------
# Bad input


def test_bad_chunks_are_named():
    with pytest.raises(ChunkError, match="3 bytes: 16-bit PCM needs an even byte count"):
        pcm_chunk(b"abc")
    with pytest.raises(ChunkError, match="NaN or infinite"):
        pcm_chunk(np.array([0.0, np.nan]))
    with pytest.raises(ChunkError, match=r"mono, got shape \(2, 2\)"):
        pcm_chunk(np.zeros((2, 2)))
    with pytest.raises(ChunkError, match="integers or floats, got <U1"):
        pcm_chunk(np.array(["a"]))
    assert pcm_chunk(np.array([0.5, -0.5])) == np.array([16384, -16384], "<i2").tobytes()
    assert len(pcm_chunk(np.zeros(441), 44100)) == 2 * 160  # resampled to 16 kHz


def test_bad_synthesis_arguments_and_updates():
    m = lip_model()
    with pytest.raises(DamError, match="lookahead must be >= 0 seconds"):
        StreamingSynth(m, lookahead=-0.1)
    with pytest.raises(DamError, match="fps must be a positive number"):
        StreamingSynth(m, fps=0)
    with pytest.raises(DamError, match="needs a DAM, got a str"):
        StreamingSynth("model")
    s = StreamingSynth(m)
    s.push(PhoneUpdate(0.2, (Alignment([(0, 0.2, "AA")]).phones[0],)))
    with pytest.raises(DamError, match="must move forward in time: 0.100s after 0.200s"):
        s.push(PhoneUpdate(0.1))
    with pytest.raises(DamError, match="final phone B starts at 0.300s, not where the last one ended"):
        s.push(PhoneUpdate(0.4, (Alignment([(0.3, 0.4, "B")]).phones[0],)))
    with pytest.raises(DamError, match="reveal must be >= 0"):
        ScriptedPhones(Alignment([(0, 1, "SIL")]), reveal=-1)


def test_bad_output_arguments():
    with pytest.raises(DamError, match="--osc 'localhost': expected HOST:PORT"):
        parse_address("localhost", "--osc")
    with pytest.raises(DamError, match="--livelink 'h:99999': expected HOST:PORT"):
        parse_address("h:99999", "--livelink")
    assert parse_address("::1:9000", "--osc") == ("::1", 9000)
    with pytest.raises(DamError, match="holds 52 or 61 values, got 3"):
        livelink_packet([0, 0, 0], 0, 60)
    with pytest.raises(DamError, match="not a Live Link Face"):
        read_livelink_packet(b"\x06\x00\x00")
    with pytest.raises(DamError, match="Live Link needs ARKit blend shapes: .*c0"):
        LiveLinkSender(["c0"], 60, "127.0.0.1")
    rec = CurvesRecorder(["jawOpen"], 60)
    with pytest.raises(DamError, match="frames out of order: frame 3 after -1"):
        rec.send(Frames(3, np.zeros((1, 1)), 0.1))


def test_a_transcript_without_words_is_an_error():
    with pytest.raises(DamError, match="no words to follow"):
        RecognizedPhones("[noise] ...")


# ---------------------------------------------------------------------------------------------
# Streaming synthesis against offline synthesis


@pytest.mark.parametrize("n_modes", [None, [1, 2, 3] * 13 + [2]])
def test_unbounded_lookahead_is_offline_synthesis(n_modes):
    m = lip_model(1, n_modes=n_modes)
    a = _alignment(LABELS, np.random.default_rng(2))
    idx, values, _ = play(m, a, lookahead=1e9, step=0.013)
    offline = synthesize(m, a).values
    assert (idx == np.arange(len(offline))).all()     # every frame once, in order
    np.testing.assert_allclose(values, offline, rtol=0, atol=1e-12)


def test_frames_leave_at_the_lookahead_in_order_and_once():
    m = lip_model(3)
    a = _alignment(LABELS, np.random.default_rng(4))
    for L in (0.0, 0.05, 0.12):
        idx, values, when = play(m, a, lookahead=L, step=0.01)
        t = idx / m.fps
        assert (idx == np.arange(len(idx))).all() and len(idx) == int(np.floor(a.end * m.fps + 1e-9)) + 1
        wait = when - t
        body = when < a.end                           # frames let out at the end of the stream wait less
        assert (wait[body] >= L - 1e-9).all() and (wait[body] <= L + 0.01 + 1e-9).all()
    # a frame, once out, is what it was: shorter lookahead changes values, never the frames already sent
    assert not np.allclose(values, synthesize(m, a).values)


def test_narrow_dominance_lets_frames_out_before_the_lookahead():
    """When no phone still to come can reach a frame, it leaves as soon as its phones are final,
    and it is exactly the offline frame."""
    m = lip_model(5)
    m.sigma[:] = 0.05                                  # exp(-0.25 / (0.0025 + 1e-4)) < 1e-6
    a = _alignment(LABELS, np.random.default_rng(6))
    idx, values, when = play(m, a, lookahead=10.0)
    np.testing.assert_allclose(values, synthesize(m, a).values, atol=1e-12)
    early = when < a.end
    assert early.mean() > 0.5 and (when[early] - idx[early] / m.fps < 0.5).all()


def test_streaming_costs_little_on_a_delayed_recognizer():
    """A 30 ms late recognizer at 100 ms lookahead stays near offline synthesis (random DAM)."""
    m = lip_model(7)
    a = _alignment(LABELS * 3, np.random.default_rng(8))
    offline = synthesize(m, a).values
    _, late, _ = play(m, a, lookahead=0.1, reveal=0.03)
    _, none, _ = play(m, a, lookahead=0.0)
    err = lambda v: np.sqrt(((v - offline) ** 2).mean()) / offline.std()  # noqa: E731
    assert err(late) < 0.5 * err(none) and err(late) < 0.3


# ---------------------------------------------------------------------------------------------
# The recognizer


@pytest.fixture(scope="module")
def dashwood_stream():
    rp = RecognizedPhones(TEXT)
    updates = [rp.feed(c) for c in file_chunks(WAV, 0.02)]
    updates.append(rp.finish())
    return rp, updates


def test_recognized_phones_follow_the_transcript_and_are_never_revised(dashwood_stream):
    from dam.aligner import Aligner
    from dam.metrics import phone_errors

    rp, updates = dashwood_stream
    final = [p for u in updates for p in u.final]
    assert final == rp.final                           # reported once, never changed after
    a = rp.alignment()                                 # contiguous from 0 to the end of the audio
    assert a.phones[0].start == 0 and abs(a.end - 5.165) < 0.011
    for u in updates[:-1]:
        assert u.provisional and abs(u.provisional[-1].end - u.time) < 1e-9
        assert abs(u.provisional[0].start - (u.final[-1].end if u.final else u.provisional[0].start)) < 1e-9
    ref = Aligner().align(WAV, TEXT)
    assert phone_errors(a.labels, ref.labels) / len(ref) <= 0.05
    starts = np.abs(np.subtract.outer(a.starts, ref.starts)).min(axis=1)
    assert np.median(starts) <= 0.015
    assert rp.heard == list(ref.info.words)


def test_a_pause_is_silence_and_the_transcript_goes_on_after_it():
    import soundfile as sf

    x, rate = sf.read(WAV, dtype="float64")
    audio = np.r_[x, np.zeros(rate), x]
    rp = RecognizedPhones(TEXT + " " + TEXT)
    report = stream_audio(lip_model(), (audio[i:i + 320] for i in range(0, len(audio), 320)), recognizer=rp)
    pause = [p for p in report.phones.phones if p.label == SIL and p.start < len(x) / rate + 0.5 < p.end]
    assert pause and pause[0].duration >= 0.9       # the mouth rests through the pause
    assert rp.heard == 2 * normalize_transcript(TEXT).words        # both sentences heard, word for word


def test_a_malformed_chunk_is_skipped_and_the_stream_goes_on():
    chunks = list(file_chunks(WAV, 0.02))[:150]       # "Mr. Dashwood paid $10 in 1999": the grammar ends at any word
    model = lip_model()
    rec_clean, rec_bad = CurvesRecorder(model.controls, 60), CurvesRecorder(model.controls, 60)
    clean = stream_audio(model, chunks, transcript=TEXT, outputs=[rec_clean])
    bad = chunks[:50] + [b"\x01", np.array([np.nan] * 10)] + chunks[50:100] + [np.zeros((3, 2))] + chunks[100:]
    with pytest.warns(MalformedChunkWarning, match="even byte count"):
        report = stream_audio(model, bad, transcript=TEXT, outputs=[rec_bad])
    assert report.malformed == 3 and report.phones.labels == clean.phones.labels
    np.testing.assert_array_equal(rec_bad.curves().values, rec_clean.curves().values)


# ---------------------------------------------------------------------------------------------
# Outputs on localhost


def test_osc_carries_every_control_in_every_frame():
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import ThreadingOSCUDPServer

    got = []
    d = Dispatcher()
    d.set_default_handler(lambda address, *values: got.append((address, values)))
    server = ThreadingOSCUDPServer(("127.0.0.1", 0), d)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    m = lip_model(9)
    a = _alignment(LABELS, np.random.default_rng(10))
    rec = CurvesRecorder(m.controls, m.fps)
    osc = OscSender(m.controls, "127.0.0.1", server.server_address[1])
    stream_alignment(m, a, outputs=[rec, osc])
    n = int(np.floor(a.end * m.fps + 1e-9)) + 1        # a frame every 1/fps from 0 to the end
    deadline = threading.Event()
    for _ in range(50):
        if len(got) >= n * len(osc.addresses):
            break
        deadline.wait(0.05)
    server.shutdown()
    names = ["/jawOpen", "/mouthClose", "/mouthPucker", "/mouthSmileLeft", "/mouthPressLeft", "/mouthPressRight"]
    assert sorted(osc.addresses) == sorted(names)
    per = {name: [v[0] for addr, v in got if addr == name] for name in names}
    assert all(len(v) == n for v in per.values()), {k: len(v) for k, v in per.items()}
    curves = rec.curves()
    np.testing.assert_allclose(per["/jawOpen"], curves["jawOpen"], atol=1e-6)        # float32 on the wire
    np.testing.assert_allclose(per["/mouthPressRight"], curves["mouthPress"], atol=1e-6)  # sideless: both sides


def test_livelink_packets_are_the_live_link_face_layout():
    values = np.arange(52) / 100.0
    packet = livelink_packet(values, 7, 30000 / 1001, subject="dam", device="DEV")
    head = bytes([6]) + (3).to_bytes(4, "big") + b"DEV" + (3).to_bytes(4, "big") + b"dam"
    head += (7).to_bytes(4, "big") + bytes(4) + (30000).to_bytes(4, "big") + (1001).to_bytes(4, "big") + bytes([61])
    assert packet[:len(head)] == head and len(packet) == len(head) + 61 * 4
    fields = read_livelink_packet(packet)
    assert fields["frame"] == 7 and abs(fields["fps"] - 29.97) < 1e-3
    np.testing.assert_allclose(fields["values"][:52], values, atol=1e-7)
    assert not fields["values"][52:].any()

    m = lip_model(11)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    rec = CurvesRecorder(m.controls, m.fps)
    stream_alignment(m, _alignment(LABELS, np.random.default_rng(12)),
                     outputs=[rec, LiveLinkSender(m.controls, m.fps, "127.0.0.1", sock.getsockname()[1])])
    packets = [read_livelink_packet(sock.recv(2048)) for _ in range(rec.n_frames)]
    sock.close()
    assert [p["frame"] for p in packets] == list(range(rec.n_frames)) and packets[0]["fps"] == 60
    np.testing.assert_allclose(np.array([p["values"][:52] for p in packets]),
                               rec.curves().values @ arkit_matrix(m.controls), atol=1e-6)


def test_a_sender_without_receiver_does_not_stop_the_stream():
    m = lip_model(13)
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()                                       # nobody listens there
    rec = CurvesRecorder(m.controls, m.fps)
    a = _alignment(LABELS, np.random.default_rng(14))
    stream_alignment(m, a, outputs=[OscSender(m.controls, "127.0.0.1", port),
                                    LiveLinkSender(m.controls, m.fps, "127.0.0.1", port), rec])
    assert rec.n_frames == int(np.floor(a.end * m.fps + 1e-9)) + 1


def test_websocket_clients_get_every_frame_and_a_dropped_one_stops_nothing():
    from websockets.sync.client import connect

    from dam.live.server import LiveServer

    rig = crossmap.load(ROOT / "meshes" / "moss")
    m = lip_model(15, controls=tuple(rig.names[:4]))
    server = LiveServer(m.controls, m.fps, rig=rig, port=0, viewer_js=__file__).start()
    try:
        with connect(f"ws://127.0.0.1:{server.port}/ws") as stay, connect(f"ws://127.0.0.1:{server.port}/ws") as drop:
            hello = json.loads(stay.recv(timeout=5))
            assert hello == {"type": "hello", "controls": list(m.controls), "fps": 60.0}
            json.loads(drop.recv(timeout=5))
            assert server.wait_for_client(5)
            rec = CurvesRecorder(m.controls, m.fps)
            a = _alignment(LABELS, np.random.default_rng(16))
            source, synth = ScriptedPhones(a), StreamingSynth(m)
            for k in range(1, int(a.end / 0.01) + 1):
                frames = synth.push(source.advance(k * 0.01))
                if k == 20:
                    drop.close()                      # a client goes away mid-stream
                for out in (rec, server):
                    out.send(frames)
            for frames in (synth.push(source.finish()), synth.finish()):
                rec.send(frames)
                server.send(frames)
            got = [json.loads(stay.recv(timeout=5)) for _ in range(rec.n_frames)]
        assert [g["i"] for g in got] == list(range(rec.n_frames))
        np.testing.assert_allclose([g["w"] for g in got], rec.curves().values, atol=1e-5)
        import urllib.request

        page = urllib.request.urlopen(server.url, timeout=5).read().decode()
        glb = urllib.request.urlopen(server.url + "model.glb", timeout=5).read()
        assert "new WebSocket" in page and glb[:4] == b"glTF"
        server.send(Frames(rec.n_frames, np.zeros((1, len(m.controls))), a.end))   # no client left: fine
    finally:
        server.close()


# ---------------------------------------------------------------------------------------------
# Command line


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
        code = main(["live", str(model_file), "--audio", str(WAV), "--transcript", str(SPEECH / "dashwood.txt"),
                     "--lookahead", "120", "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    curves = crossmap.load(out)
    assert isinstance(curves, Curves) and curves.n_frames == summary["n_frames"] == int(5.165 * 60) + 1
    assert summary["lookahead_ms"] == 120 and summary["latency_clock"] == "audio" and summary["source"] == "transcript"
    assert 100 <= summary["latency_ms"]["p50"] <= summary["latency_ms"]["p95"] <= 140
    assert 0 < summary["real_time_factor"] < 1 and summary["words"][:2] == ["mister", "dashwood"]


def test_the_microphone_source_reads_blocks_until_told_to_stop(monkeypatch):
    """sounddevice's input stream stood in for by one that plays the recording's first 0.1 s."""
    import sys
    import types

    from dam.live.session import mic_chunks

    pcm = b"".join(list(file_chunks(WAV, 0.02))[:5])

    class Stream:
        def __init__(self, *, samplerate, channels, dtype, blocksize, device, callback):
            assert (samplerate, channels, dtype) == (16000, 1, "int16")
            self.blocksize, self.callback = blocksize, callback

        def __enter__(self):
            n = 2 * self.blocksize
            for i in range(0, len(pcm), n):
                self.callback(pcm[i:i + n], self.blocksize, None, None)
            return self

        def __exit__(self, *exc):
            return False

    monkeypatch.setitem(sys.modules, "sounddevice", types.SimpleNamespace(RawInputStream=Stream))
    assert b"".join(mic_chunks(0.02, seconds=0.1)) == pcm

    def no_device(**kwargs):
        raise RuntimeError("Error querying device -1")

    monkeypatch.setitem(sys.modules, "sounddevice", types.SimpleNamespace(RawInputStream=no_device))
    with pytest.raises(DamError, match="--mic: no usable microphone"):
        next(mic_chunks())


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

    from dam.page import MODEL_VIEWER_ENV

    monkeypatch.setenv(MODEL_VIEWER_ENV, __file__)        # any script will do: the page is not opened here
    got = []
    d = Dispatcher()
    d.set_default_handler(lambda address, *values: got.append(address))
    osc = ThreadingOSCUDPServer(("127.0.0.1", 0), d)
    threading.Thread(target=osc.serve_forever, daemon=True).start()
    unreal = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    unreal.bind(("127.0.0.1", 0))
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
    argv = ["live", str(model_file), "--audio", str(WAV), "--transcript", str(SPEECH / "dashwood.txt"),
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
