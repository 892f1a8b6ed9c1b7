"""The live page's server (dam.live.server): WebSocket clients get every frame, a dropped one stops
nothing, and the page and the character are served over HTTP."""

import json
import urllib.request

import numpy as np

import crossmap
from dam.live.outputs import CurvesRecorder
from dam.live.phones import ScriptedPhones
from dam.live.server import LiveServer
from dam.live.synth import Frames, StreamingSynth

from fixtures import LIVE_LABELS, MESHES, lip_model, random_alignment


def test_websocket_clients_get_every_frame_and_a_dropped_one_stops_nothing():
    from websockets.sync.client import connect

    from dam.live.server import LiveServer

    rig = crossmap.load(MESHES / "moss")
    m = lip_model(15, controls=tuple(rig.controls[:4]))
    server = LiveServer(m.controls, m.fps, rig=rig, port=0, viewer_js=__file__).start()
    try:
        with connect(f"ws://127.0.0.1:{server.port}/ws") as stay, connect(f"ws://127.0.0.1:{server.port}/ws") as drop:
            hello = json.loads(stay.recv(timeout=5))
            assert hello == {"type": "hello", "controls": list(m.controls), "fps": 60.0}
            json.loads(drop.recv(timeout=5))
            assert server.wait_for_client(5)
            rec = CurvesRecorder(m.controls, m.fps)
            a = random_alignment(LIVE_LABELS, np.random.default_rng(16))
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
        page = urllib.request.urlopen(server.url, timeout=5).read().decode()
        glb = urllib.request.urlopen(server.url + "model.glb", timeout=5).read()
        assert "new WebSocket" in page and glb[:4] == b"glTF"
        server.send(Frames(rec.n_frames, np.zeros((1, len(m.controls))), a.end))   # no client left: fine
    finally:
        server.close()
