"""Where live frames go (dam.live.outputs): bad arguments, then OSC and Live Link Face packets
received on localhost, and a sender whose receiver is gone."""

import socket
import threading

import numpy as np
import pytest

from dam.errors import DamError
from dam.live.outputs import (CurvesRecorder, LiveLinkSender, OscSender, arkit_matrix, livelink_packet, parse_address,
                              read_livelink_packet)
from dam.live.session import stream_alignment
from dam.live.synth import Frames

from fixtures import LIVE_LABELS, lip_model, random_alignment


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


def test_osc_carries_every_control_in_every_frame():
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import ThreadingOSCUDPServer

    got = []
    d = Dispatcher()
    d.set_default_handler(lambda address, *values: got.append((address, values)))
    server = ThreadingOSCUDPServer(("127.0.0.1", 0), d)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    m = lip_model(9)
    a = random_alignment(LIVE_LABELS, np.random.default_rng(10))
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
    stream_alignment(m, random_alignment(LIVE_LABELS, np.random.default_rng(12)),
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
    a = random_alignment(LIVE_LABELS, np.random.default_rng(14))
    stream_alignment(m, a, outputs=[OscSender(m.controls, "127.0.0.1", port),
                                    LiveLinkSender(m.controls, m.fps, "127.0.0.1", port), rec])
    assert rec.n_frames == int(np.floor(a.end * m.fps + 1e-9)) + 1
