"""The ``dam live --serve`` page in a real headless Chromium: it loads the character, receives
frames over the WebSocket and sets the mesh's morph target weights from them."""

import contextlib
import json
import os
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

import crossmap
from dam.live.server import LiveServer
from dam.live.session import stream_alignment

from fixtures import CHROMIUM, LIVE_LABELS, MESHES, TOOLS, VIEWER_JS, lip_model, random_alignment


@pytest.mark.skipif(not VIEWER_JS.is_file(), reason="model-viewer (installed into .tools by make test) missing")
def test_the_page_animates_the_morph_targets_from_the_stream():
    if CHROMIUM is None:
        pytest.skip("Debian's chromium package is not installed (apt-get install chromium); .ci/run installs it")
    if shutil.which("node") is None or not (TOOLS / "playwright-core").is_dir():
        pytest.skip("node or playwright-core (installed into .tools by make test) missing")
    rig = crossmap.load(MESHES / "moss")
    model = lip_model(21, controls=("jawOpen", "mouthClose", "mouthPucker", "mouthFunnel"))
    assert all(c in rig.controls for c in model.controls)
    server = LiveServer(model.controls, model.fps, rig=rig, port=0, viewer_js=VIEWER_JS).start()
    script = Path(__file__).parent / "js" / "live_check.js"
    browser = subprocess.Popen(["node", str(script), server.url, CHROMIUM],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "NODE_PATH": str(TOOLS)})
    stop = threading.Event()

    class UntilStopped:
        """The server, until the browser is done (then the stream is cut short)."""

        def send(self, frames):
            if stop.is_set():
                raise InterruptedError
            server.send(frames)

        def close(self):
            pass

    def play():
        with contextlib.suppress(InterruptedError):
            stream_alignment(model, a, outputs=[UntilStopped()], realtime=True)

    a = random_alignment(LIVE_LABELS * 40, np.random.default_rng(22))       # a minute of speech at most, in real time
    streamer = threading.Thread(target=play)
    try:
        assert server.wait_for_client(60), "the page never connected"
        line = browser.stdout.readline()                              # the character is loaded
        assert json.loads(line) == {"event": "loaded"}, line
        streamer.start()
        out, err = browser.communicate(timeout=120)
    finally:
        stop.set()
        browser.kill()
        if streamer.is_alive():
            streamer.join()
        server.close()
    assert browser.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["loaded"] is True and report["errors"] == [], report
    first, second = report["first"], report["second"]
    assert second["frames"] > first["frames"] > 0 and second["last"] > first["last"]
    for r in (first, second):      # the mesh holds the weights of the frame last received
        for c in model.controls:
            assert abs(r["applied"][c] - r["weights"][c]) < 1e-6, (c, r)
    assert any(abs(first["applied"][c] - second["applied"][c]) > 1e-3 for c in model.controls), report
