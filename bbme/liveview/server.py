"""The live view's HTTP server: the page, MJPEG streams of the annotated frames and the Fig. 3
panels, and the newest findings as JSON and as server-sent events.

Routes: ``/`` the page; ``/stream.mjpg`` (``?view=panels`` for the panels)
a ``multipart/x-mixed-replace`` JPEG stream; ``/state.json`` the newest
frame's record plus ``fps``, ``version`` and ``done``; ``/events`` the same
record as an ``EventSource`` stream, one event per frame a client keeps up
with, then an ``end`` event.
"""

from __future__ import annotations

import json
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qs, urlsplit

from .address import parse_address
from .state import VIEWS, LatestFrame

__all__ = ["LiveView", "start_live_view"]

BOUNDARY = "bbmeframe"
#: How long a connection waits for a new frame before it checks whether the run ended.
POLL_S = 0.5


class _Handler(BaseHTTPRequestHandler):
    server_version = "bbme-liveview"
    latest: LatestFrame  # set on the server's handler class
    page: bytes

    def log_message(self, format, *args):  # the command's output is its own; no access log
        pass

    def do_GET(self):
        url = urlsplit(self.path)
        routes = {"/": self._page, "/index.html": self._page, "/stream.mjpg": self._stream,
                  "/state.json": self._state, "/events": self._events}
        route = routes.get(url.path)
        if route is None:
            self.send_error(404, "no such page")
            return
        try:
            route(parse_qs(url.query))
        except (BrokenPipeError, ConnectionResetError):
            pass  # the browser went away

    def _headers(self, content_type: str, length: int | None = None) -> None:
        self.send_response(200)
        self.send_header("Content-Type", content_type)
        self.send_header("Cache-Control", "no-store")
        if length is not None:
            self.send_header("Content-Length", str(length))
        self.end_headers()

    def _page(self, query):
        self._headers("text/html; charset=utf-8", len(self.page))
        self.wfile.write(self.page)

    def _state(self, query):
        body = json.dumps(self.latest.state()).encode()
        self._headers("application/json", len(body))
        self.wfile.write(body)

    def _stream(self, query):
        view = query.get("view", ["annotated"])[0]
        if view not in VIEWS:
            self.send_error(400, f"view must be one of {', '.join(VIEWS)}")
            return
        self._headers(f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        sent = 0
        while True:
            version = self.latest.wait_newer(sent, POLL_S)
            if version > sent:
                version, data = self.latest.jpeg(view)
                if data:
                    self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                     f"Content-Length: {len(data)}\r\n\r\n".encode() + data + b"\r\n")
                    self.wfile.flush()
                sent = version
            elif self.latest.closed:
                return

    def _events(self, query):
        self._headers("text/event-stream")
        sent = 0
        while True:
            version = self.latest.wait_newer(sent, POLL_S)
            if version > sent:
                state = self.latest.state()
                self.wfile.write(f"data: {json.dumps(state)}\n\n".encode())
                self.wfile.flush()
                sent = state["version"]
            elif self.latest.closed:
                self.wfile.write(b"event: end\ndata: {}\n\n")
                self.wfile.flush()
                return
            else:
                self.wfile.write(b": waiting\n\n")  # keeps the connection alive through idle proxies
                self.wfile.flush()


class _IPv6Server(ThreadingHTTPServer):
    address_family = socket.AF_INET6


class LiveView:
    """A running live view: :meth:`publish` each frame's findings, :meth:`close` at the end.

    Attributes
    ----------
    url : str
        Where a browser finds the page.
    """

    def __init__(self, host: str, port: int, params):
        self.latest = LatestFrame(params)
        page = resources.files("bbme.liveview").joinpath("page.html").read_bytes()
        handler = type("LiveViewHandler", (_Handler,), {"latest": self.latest, "page": page})
        server_class = _IPv6Server if ":" in host else ThreadingHTTPServer
        self._server = server_class((host, port), handler)
        self._server.daemon_threads = True
        bound_host, bound_port = self._server.server_address[:2]
        shown = f"[{bound_host}]" if ":" in bound_host else bound_host
        self.url = f"http://{shown}:{bound_port}/"
        self._thread = threading.Thread(target=self._server.serve_forever, name="bbme-liveview", daemon=True)
        self._thread.start()

    def publish(self, frame, result, steering, record: dict) -> None:
        """Show this frame next (returns at once; see :class:`LatestFrame`)."""
        self.latest.publish(frame, result, steering, record)

    def close(self) -> None:
        """End the streams (browsers get the ``end`` event) and stop the server."""
        self.latest.close()
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=5)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def start_live_view(address: str, *, params, allow_any: bool = False) -> LiveView:
    """Start serving the live view at ``address`` (``HOST:PORT``, see :func:`parse_address`).

    Parameters
    ----------
    address : str
    params : bbme.Params
        The detector's settings (the panels draw with them).
    allow_any : bool, keyword-only
        Allow an address that is not the loopback.

    Raises
    ------
    ValueError
        A bad or non-loopback address.
    OSError
        The address cannot be bound (in use, not this machine's).
    """
    host, port = parse_address(address, allow_any=allow_any)
    return LiveView(host, port, params)
