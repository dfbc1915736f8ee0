"""A live meshcat viewer: meshcat's ZMQ/web server on 127.0.0.1 in a child process.

meshcat 0.3.2's own ``Visualizer()`` starts the same server but keeps its stdout/stderr pipes
unread, prints to stdout, has no working ``close()`` and serves its web page on every
interface. :class:`MeshcatViewer` starts the server itself (meshcat's
``meshcat.servers.zmqserver`` main with both sockets on 127.0.0.1 only, in its own session
so a terminal's Ctrl-C reaches only this process), talks to it over one ZMQ REQ socket with timeouts, and
:meth:`MeshcatViewer.stop` terminates it (then kills it after a grace period) and waits for it,
so no process is left behind.

The page to open is the project's own (:func:`viz.html.live_page_html`, at
``/rrt-inhand/`` on the same server), not meshcat's ``/static/`` page: the layout of the static
export (meshcat's Controls panel and the legend in a right column that the drawing never
extends under, the playback bar below the drawing, the camera fitted to the drawing's pane),
fed by meshcat's own websocket. Its script comes from meshcat's bundled files on the same
server; nothing is fetched from the internet.
"""

from __future__ import annotations

import atexit
import re
import subprocess
import sys
import threading
import time
import webbrowser
from collections.abc import Callable
from typing import IO

import umsgpack
import zmq

from rrt_inhand.errors import RrtInhandError

from .html import LIVE_PATH, PAGE_NODE, live_page_html, page_data_command
from .scene import Scene

_URL_LINE = re.compile(r"^(zmq_url|web_url)=(\S+)$")

HOST = "127.0.0.1"
# meshcat 0.3.2's server binds its ZMQ socket to tcp://127.0.0.1 (from port 6000) but starts its
# web server with tornado's ``Application.listen(port)``, whose default address "" means every
# interface (0.0.0.0 and [::]) although it prints 127.0.0.1. The child runs meshcat's own main()
# with ``listen`` pinned to loopback, and one more route on its web app: the project's page
# (read from stdin before the server starts) at LIVE_PATH.
_SERVER = f"""
import sys
import tornado.web
from meshcat.servers import zmqserver

PAGE = sys.stdin.buffer.read()
_listen = tornado.web.Application.listen

def _loopback_listen(self, port, address="", **kwargs):
    return _listen(self, port, address={HOST!r}, **kwargs)

class _Page(tornado.web.RequestHandler):
    def get(self):
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        self.write(PAGE)

_make_app = zmqserver.ZMQWebSocketBridge.make_app

def _make_app_with_page(self):
    app = _make_app(self)
    app.add_handlers(r".*", [({LIVE_PATH!r}, _Page)])
    return app

tornado.web.Application.listen = _loopback_listen
zmqserver.ZMQWebSocketBridge.make_app = _make_app_with_page
zmqserver.main()
"""


class ViewerError(RrtInhandError):
    """The meshcat server could not be started, did not answer, or rejected a command."""


def _drain(stream: IO[bytes]) -> None:
    for _ in iter(stream.readline, b""):
        pass


class MeshcatViewer:
    """A meshcat server for one session; use as a context manager or call :meth:`stop`.

    ``timeout`` (s) bounds the server's start-up and each command's reply. ``web_url`` is the
    project's page (open this one), ``meshcat_url`` meshcat's own page on the same server.
    """

    def __init__(self, *, timeout: float = 20.0) -> None:
        self.timeout = float(timeout)
        self._proc: subprocess.Popen[bytes] | None = None
        self._context: zmq.Context | None = None
        self._socket: zmq.Socket | None = None
        self.zmq_url: str | None = None
        self.web_url: str | None = None
        self.meshcat_url: str | None = None

    # -- life cycle ----------------------------------------------------------------------------
    def start(self) -> str:
        """Start the server (if not running) and return the page's URL (http://127.0.0.1:...)."""
        if self._proc is not None:
            return str(self.web_url)
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            start_new_session=True)
        atexit.register(self.stop)
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(live_page_html().encode("utf-8"))
            self._proc.stdin.close()
        except OSError:
            pass  # the child died at once: reported below as a server that did not start
        urls: dict[str, str] = {}
        assert self._proc.stdout is not None
        reader = threading.Thread(target=self._read_urls, args=(self._proc.stdout, urls),
                                  daemon=True)
        reader.start()
        reader.join(self.timeout)
        if len(urls) < 2:
            code = self._proc.poll()
            self.stop()
            raise ViewerError("meshcat server did not start within "
                              f"{self.timeout:g} s (exit code {code})")
        # keep reading the server's stdout so that it can never block on a full pipe
        threading.Thread(target=_drain, args=(self._proc.stdout,), daemon=True).start()
        self.zmq_url, self.meshcat_url = urls["zmq_url"], urls["web_url"]
        # meshcat prints http://127.0.0.1:PORT/static/ (its own page)
        self.web_url = self.meshcat_url.split("/static/")[0].rstrip("/") + LIVE_PATH
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.REQ)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.RCVTIMEO, int(1000 * self.timeout))
        self._socket.setsockopt(zmq.SNDTIMEO, int(1000 * self.timeout))
        self._socket.connect(self.zmq_url)
        return self.web_url

    @staticmethod
    def _read_urls(stream: IO[bytes], urls: dict[str, str]) -> None:
        while len(urls) < 2:
            line = stream.readline()
            if not line:
                return
            m = _URL_LINE.match(line.decode("utf-8", "replace").strip())
            if m:
                urls[m.group(1)] = m.group(2)

    def stop(self) -> None:
        """Stop the server and wait for it to exit (idempotent)."""
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
        if self._context is not None:
            self._context.term()
            self._context = None
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=5.0)
            if proc.stdout is not None:
                proc.stdout.close()
        atexit.unregister(self.stop)

    def __enter__(self) -> MeshcatViewer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def pid(self) -> int | None:
        """Process id of the running server, or None."""
        return None if self._proc is None else self._proc.pid

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._proc is not None and self._proc.poll() is None

    # -- commands ------------------------------------------------------------------------------
    def _request(self, frames: list[bytes]) -> bytes:
        if self._socket is None:
            raise ViewerError("meshcat viewer is not running (call start() first)")
        try:
            self._socket.send_multipart(frames)
            return self._socket.recv()
        except zmq.ZMQError as err:
            raise ViewerError(f"meshcat server did not answer: {err}") from None

    def show(self, scene: Scene) -> None:
        """Replace what the viewer shows by ``scene`` (browsers connected later get it too).

        The page's data command (:func:`viz.html.page_data_command`) goes last: the server
        sends what it holds in its tree's order, and a node deleted and set again is its
        root's last child, so a page gets it after the whole scene.
        """
        frames = [(b"delete", p.encode(), umsgpack.packb({"type": "delete", "path": p}))
                  for p in ("/meshcat", PAGE_NODE)]
        frames += [(t.encode(), p.encode(), d) for t, p, d in scene.commands]
        t, p, d = page_data_command(scene)
        frames.append((t.encode(), p.encode(), d))
        for f in frames:
            reply = self._request(list(f))
            if reply != b"ok":
                raise ViewerError(f"meshcat server rejected {f[0].decode()} {f[1].decode()}: "
                                  f"{reply[:200]!r}")

    def scene_html(self) -> str:
        """The server's own static snapshot (meshcat's ``get_scene``) of what it holds."""
        return self._request([b"get_scene"]).decode("utf-8")


def serve(scene: Scene, *, open_browser: bool = False, out: Callable[[str], None] = print,
          poll_seconds: float = 0.5, viewer: MeshcatViewer | None = None) -> None:
    """Show ``scene`` in a local meshcat server and block until Ctrl-C, then stop the server.

    Prints (through ``out``) the URL of the page to open (:class:`MeshcatViewer`'s ``web_url``).
    If the server dies, raises :class:`ViewerError`.
    This backs ``rrt-inhand view PLAN [--tree T.json]``.
    """
    v = viewer or MeshcatViewer()
    try:
        url = v.start()
        v.show(scene)
        out(f"meshcat viewer: {url}  (Ctrl-C to stop)")
        if open_browser:
            webbrowser.open(url, new=2)
        while v.running:
            time.sleep(poll_seconds)
        raise ViewerError("meshcat server exited unexpectedly")
    except KeyboardInterrupt:
        out("stopping the meshcat viewer")
    finally:
        v.stop()
