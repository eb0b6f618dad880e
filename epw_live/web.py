"""The dashboard's HTTP side (stdlib only, no rclpy): the page, its live feed, its commands.

``GET /`` the page and ``GET /static/<file>`` its assets (shipped in ``static/``, no CDN,
no build step); ``GET /events`` a Server-Sent Events stream of the frames (JSON, ~30 Hz:
:mod:`.frame`), the newest frame first; ``GET /foxglove_layout.json`` the Foxglove layout;
``POST /api/steer`` ``{"delta": rad}`` and ``POST /api/stop`` hand a command to the bridge
(``on_command``), which acts on it in its own thread.

SSE instead of a WebSocket: one-way push is all the page needs, ``http.server`` speaks it,
and commands are rare POSTs.  Each client has a short queue; a slow one loses frames, it
never holds the bridge's timer.  Commands need ``Content-Type: application/json`` and, if the
browser sends an ``Origin``, the page's own: another web site open in the same browser cannot
steer or stop the chair (a cross-site POST of JSON needs a CORS preflight this server never
grants).  With a token (``epw-live --allow-network``), ``/events`` and the commands need it
too: ``?token=`` on the URL or ``Authorization: Bearer`` (the page, opened as
``http://HOST:PORT/?token=...``, passes it on); the page and its assets do not.  The steering
value is checked by :func:`epw_live.inputs.check_steer`, as Foxglove's.
"""

from __future__ import annotations

import hmac
import json
import queue
import threading
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from epw_live.inputs import MAX_DELTA, Command, check_steer
from epw_live.registry import LiveError

__all__ = ["MAX_DELTA", "Command", "DashboardServer", "Hub", "parse_steer", "same_origin"]

HERE = Path(__file__).resolve().parent
STATIC = HERE / "static"
LAYOUT = HERE / "foxglove_layout.json"
TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
         ".css": "text/css; charset=utf-8", ".json": "application/json", ".png": "image/png",
         ".svg": "image/svg+xml"}
KEEPALIVE_S = 5.0
PAGE = "the page"  # (the commands' source, in the bridge's log)


class Hub:
    """Fans each frame out to the connected SSE clients (a queue each; full = frame dropped
    for that client)."""

    def __init__(self, depth: int = 4) -> None:
        self.depth = depth
        self.lock = threading.Lock()
        self.clients: list[queue.Queue[str]] = []
        self.newest: str | None = None
        self.closed = threading.Event()
        self.dropped = 0

    def publish(self, text: str) -> None:
        with self.lock:
            self.newest = text
            clients = list(self.clients)
        for q in clients:
            try:
                q.put_nowait(text)
            except queue.Full:
                self.dropped += 1

    def join(self) -> queue.Queue[str]:
        q: queue.Queue[str] = queue.Queue(maxsize=self.depth)
        with self.lock:
            self.clients.append(q)
            if self.newest is not None:
                q.put_nowait(self.newest)
        return q

    def leave(self, q: queue.Queue[str]) -> None:
        with self.lock:
            if q in self.clients:
                self.clients.remove(q)


def parse_steer(body: bytes) -> float:
    """``{"delta": rad}`` -> δ, finite and within ±MAX_DELTA; LiveError otherwise."""
    try:
        doc = json.loads(body.decode("utf-8"))
        delta = doc["delta"]
    except (ValueError, KeyError, TypeError, UnicodeDecodeError) as err:
        raise LiveError(f'steer: body must be {{"delta": <rad>}} ({err})') from None
    return check_steer(delta)


def same_origin(origin: str | None, host: str | None) -> bool:
    """True if there is no ``Origin`` (not a browser's cross-site request) or its host:port
    is the request's ``Host``."""
    if origin is None:
        return True
    return host is not None and urlsplit(origin).netloc == host


class _Handler(BaseHTTPRequestHandler):
    server: DashboardServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base's name)
        pass  # (a request log line per asset would drown the bridge's own log)

    def _send(self, status: int, body: bytes, ctype: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, status: int, doc: dict[str, Any]) -> None:
        self._send(status, json.dumps(doc).encode(), "application/json")

    def _authorized(self) -> bool:
        """True without a token, or when the request carries it (query or header)."""
        token = self.server.token
        if token is None:
            return True
        given = (parse_qs(urlsplit(self.path).query).get("token") or [""])[0]
        auth = self.headers.get("Authorization") or ""
        if not given and auth.lower().startswith("bearer "):
            given = auth[7:].strip()
        return hmac.compare_digest(given.encode(), token.encode())

    def do_GET(self) -> None:
        path = urlsplit(self.path).path
        if path == "/events":
            if not self._authorized():
                self._json(HTTPStatus.FORBIDDEN, {"error": "no valid token"})
                return
            self._events()
            return
        if path in ("/", "/index.html"):
            f: Path | None = STATIC / "index.html"
        elif path == "/foxglove_layout.json":
            f = LAYOUT
        elif path.startswith("/static/"):
            name = path[len("/static/"):]
            f = STATIC / name if name in self.server.assets else None
        else:
            f = None
        if f is None or not f.is_file():
            self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")
            return
        self._send(HTTPStatus.OK, f.read_bytes(), TYPES.get(f.suffix, "application/octet-stream"))

    def do_POST(self) -> None:
        path = urlsplit(self.path).path
        n = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(min(n, 4096)) if n > 0 else b""
        ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip()
        if not self._authorized():
            self._json(HTTPStatus.FORBIDDEN, {"error": "no valid token"})
            return
        if ctype != "application/json" or not same_origin(self.headers.get("Origin"),
                                                          self.headers.get("Host")):
            self._json(HTTPStatus.FORBIDDEN, {"error": "commands need Content-Type "
                                              "application/json from this page's origin"})
            return
        try:
            if path == "/api/steer":
                cmd: Command = ("steer", parse_steer(body), PAGE)
            elif path == "/api/stop":
                cmd = ("stop", None, PAGE)
            else:
                self._json(HTTPStatus.NOT_FOUND, {"error": f"no command {path}"})
                return
        except LiveError as err:
            self._json(HTTPStatus.BAD_REQUEST, {"error": str(err)})
            return
        self.server.on_command(cmd)
        self._json(HTTPStatus.ACCEPTED, {"accepted": cmd[0], "value": cmd[1]})

    def _events(self) -> None:
        hub = self.server.hub
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        q = hub.join()
        try:
            while not hub.closed.is_set():
                try:
                    text = q.get(timeout=KEEPALIVE_S)
                    out = f"data: {text}\n\n"
                except queue.Empty:
                    out = ": keepalive\n\n"
                self.wfile.write(out.encode())
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        finally:
            hub.leave(q)


class DashboardServer(ThreadingHTTPServer):
    """The page's server: :meth:`start` serves in a daemon thread, :meth:`close` ends it."""

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, host: str, port: int, on_command: Callable[[Command], None],
                 hub: Hub | None = None, token: str | None = None) -> None:
        try:
            super().__init__((host, port), _Handler)
        except OSError as err:
            raise LiveError(f"dashboard: cannot listen on http://{host}:{port} ({err.strerror}"
                            "); choose another --http-port") from None
        self.on_command = on_command
        self.token = token
        self.hub = hub or Hub()
        self.assets = frozenset(p.name for p in STATIC.iterdir() if p.is_file())
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host!s}:{port}/"

    def start(self) -> None:
        self._thread = threading.Thread(target=self.serve_forever, name="dashboard",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        self.hub.closed.set()
        self.shutdown()
        self.server_close()
