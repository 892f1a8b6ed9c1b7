"""``dam live --serve``: one port serving a page that animates the character, and the frames over
a WebSocket (websockets, on its own thread and event loop).

``GET /`` is the page (``page.html`` beside this module), ``/model.glb`` the character's glTF
with its morph targets, ``/model-viewer.min.js`` the WebGL viewer the demo page uses
(:func:`dam.show.page.find_model_viewer`); ``/ws`` upgrades to the WebSocket. Each client first gets
``{"type": "hello", "controls": [...], "fps": F}``, then one ``{"type": "frame", "i": i, "t": t,
"w": [...]}`` per frame. Frames go out with :func:`websockets.asyncio.server.broadcast`, which
never waits for a client: one that is gone or too slow (more than ``max_buffer`` bytes waiting)
misses frames, and the stream and the other clients go on.
"""

from __future__ import annotations

import asyncio
import io
import json
import threading
from http import HTTPStatus
from pathlib import Path

from dam.errors import DamError

__all__ = ["LiveServer", "PAGE"]

PAGE = Path(__file__).with_name("page.html")


class LiveServer:
    """The page, the character and the frames on ``host:port`` (port 0: any free port).

    Parameters
    ----------
    controls : sequence of str
    fps : float
    rig : crossmap.Rig, the character the page shows (its morph targets named as the controls)
    host, port : where to listen (default localhost)
    viewer_js : model-viewer's script (default: found as the demo page finds it)
    max_buffer : bytes a client may have waiting before it misses frames
    """

    def __init__(self, controls, fps: float, *, rig, host: str = "127.0.0.1", port: int = 8000, viewer_js=None,
                 max_buffer: int = 1 << 20):
        import crossmap

        from dam.show.page import find_model_viewer

        missing = [c for c in controls if c not in rig.controls]
        if missing:
            raise DamError(f"the page's character lacks the controls {', '.join(missing)}")
        self.controls, self.fps, self.host, self.port = list(controls), float(fps), host, port
        self.max_buffer = max_buffer
        glb = io.BytesIO()
        crossmap.save(rig, glb, format="glb")
        self._files = {"/": (PAGE.read_bytes(), "text/html; charset=utf-8"),
                       "/model.glb": (glb.getvalue(), "model/gltf-binary"),
                       "/model-viewer.min.js": (Path(find_model_viewer(viewer_js)).read_bytes(), "text/javascript")}
        self._hello = json.dumps({"type": "hello", "controls": self.controls, "fps": self.fps})
        self._clients: set = set()
        self._connected = threading.Event()
        self._loop = None
        self._thread = None
        self.n_clients = 0

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def start(self) -> "LiveServer":
        """Listen (on a thread of its own); returns once the port is bound."""
        ready, failure = threading.Event(), []

        def run():
            from websockets.asyncio.server import serve

            async def main():
                try:
                    server = await serve(self._handler, self.host, self.port, process_request=self._http,
                                         max_size=2 ** 16)
                except OSError as e:
                    failure.append(e)
                    ready.set()
                    return
                self.port = server.sockets[0].getsockname()[1]
                self._stop = asyncio.Event()
                ready.set()
                async with server:
                    await self._stop.wait()

            self._loop = asyncio.new_event_loop()
            self._loop.run_until_complete(main())
            self._loop.close()

        self._thread = threading.Thread(target=run, name="dam-live-server", daemon=True)
        self._thread.start()
        ready.wait()
        if failure:
            raise DamError(f"--serve: cannot listen on {self.host}:{self.port} ({failure[0].strerror or failure[0]})")
        return self

    def _http(self, connection, request):
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        if request.path == "/ws":
            return None
        body, kind = self._files.get(request.path.split("?")[0], (None, None))
        if body is None:
            return connection.respond(HTTPStatus.NOT_FOUND, "not found\n")
        headers = Headers([("Content-Type", kind), ("Content-Length", str(len(body))), ("Cache-Control", "no-store")])
        return Response(200, "OK", headers, body)

    async def _handler(self, websocket):
        await websocket.send(self._hello)
        self._clients.add(websocket)
        self.n_clients += 1
        self._connected.set()
        try:
            await websocket.wait_closed()
        finally:
            self._clients.discard(websocket)

    def wait_for_client(self, timeout: float | None = None) -> bool:
        """Block until a page has connected (True), or ``timeout`` seconds passed (False)."""
        return self._connected.wait(timeout)

    def send(self, frames) -> None:
        """Broadcast each frame (from any thread; returns at once)."""
        if not len(frames) or self._loop is None:
            return
        messages = [json.dumps({"type": "frame", "i": int(i), "t": round(i / self.fps, 6),
                                "w": [round(v, 5) for v in row]})
                    for i, row in zip(frames.indices.tolist(), frames.values.tolist())]
        try:
            self._loop.call_soon_threadsafe(self._broadcast, messages)
        except RuntimeError:  # the loop has stopped
            pass

    def _broadcast(self, messages) -> None:
        from websockets.asyncio.server import broadcast

        clients = [c for c in self._clients if c.transport is not None
                   and c.transport.get_write_buffer_size() <= self.max_buffer]
        for m in messages:
            broadcast(clients, m)

    def close(self) -> None:
        if self._loop is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
            self._thread.join(timeout=5)
