"""The gate in front of the Foxglove server: origin and token checked before the WebSocket opens.

foxglove-sdk's server shows its callbacks neither the client's address nor its HTTP headers,
and a WebSocket is not subject to a browser's same-origin policy: any web page open in the
operator's browser could connect to ``ws://127.0.0.1:8765`` and publish.  So when the server
takes operator inputs, it listens on a loopback port of its own and the gate listens on the
public ``HOST:PORT``.  For each connection the gate reads the HTTP upgrade request
(:func:`check_handshake`, pure) and refuses it with ``403 Forbidden`` unless

- its ``Origin`` header, if any (browsers send one), is one of the allowed origins
  (default :data:`FOXGLOVE_ORIGINS`, ``--allow-origin`` adds more), and
- with a token set (``EPW_LIVE_TOKEN`` or ``--token-file``), the request carries it: a
  ``token=`` query parameter (``ws://HOST:PORT/?token=...``: what a Foxglove connection URL
  can carry) or ``Authorization: Bearer ...``, compared in constant time.

A client let in is passed to the server (the request without its token), and the gate
advertises one client channel in its name first, ``/_epw_gate/<secret>`` (a random secret per
bridge): the bridge takes operator inputs only from clients that did
(:class:`epw_live.inputs.ClientInputs`), so a client that reaches the server's own port
directly can read but not act.  Then the bytes are copied both ways unchanged.
"""

from __future__ import annotations

import hmac
import json
import os
import socket
import threading
from collections.abc import Sequence
from urllib.parse import parse_qsl, urlencode, urlsplit

from epw_core.errors import EpwError
from epw_live.inputs import GATE_TOPIC
from epw_live.registry import LiveError

FOXGLOVE_ORIGINS = ("https://app.foxglove.dev",)
"""Origins let in by default besides none at all (the Foxglove web app's)."""
MAX_HEAD = 16384
GATE_CHANNEL_ID = 0x7FFF_FFF0  # (client channel ids: the Foxglove app counts from 1)


class RefusedError(EpwError):
    """A handshake the gate refuses (the reason goes to the client with the 403)."""


def _token_ok(given: str | None, token: str) -> bool:
    return given is not None and hmac.compare_digest(given.encode(), token.encode())


def check_handshake(head: bytes, *, token: str | None, origins: Sequence[str]) -> bytes:
    """The upgrade request ``head`` (through the blank line) as it goes to the server (the
    token taken out), or :class:`RefusedError` with the reason."""
    try:
        text = head.decode("latin-1")
        request, *lines = text.split("\r\n")
        method, target, version = request.split(" ")
    except ValueError:
        raise RefusedError("not an HTTP request") from None
    if method != "GET":
        raise RefusedError(f"{method}: only GET (a WebSocket upgrade)")
    headers: list[tuple[str, str]] = []
    for line in lines:
        if not line:
            continue
        name, sep, value = line.partition(":")
        if not sep:
            raise RefusedError(f"bad header line {line[:40]!r}")
        headers.append((name.strip(), value.strip()))
    lower = {k.lower(): v for k, v in headers}
    origin = lower.get("origin")
    if origin is not None and origin not in origins:
        raise RefusedError(f"origin {origin!r} is not allowed (allowed: none, or "
                      f"{', '.join(origins)}; epw-live --allow-origin adds one)")
    url = urlsplit(target)
    query = parse_qsl(url.query, keep_blank_values=True)
    if token is not None:
        given = dict(query).get("token")
        auth = lower.get("authorization", "")
        if auth.lower().startswith("bearer "):
            given = given or auth[7:].strip()
        if not _token_ok(given, token):
            raise RefusedError("no valid token (ws://HOST:PORT/?token=... or Authorization: "
                               "Bearer)")
    rest = urlencode([(k, v) for k, v in query if k != "token"])
    path = (url.path or "/") + (f"?{rest}" if rest else "")
    kept = [f"{k}: {v}" for k, v in headers if k.lower() != "authorization"]
    return "\r\n".join([f"GET {path} {version}", *kept, "", ""]).encode("latin-1")


def gate_frame(secret: str) -> bytes:
    """The masked client text frame advertising the gate's channel for ``secret``."""
    doc = {"op": "advertise", "channels": [{
        "id": GATE_CHANNEL_ID, "topic": GATE_TOPIC + secret, "encoding": "json",
        "schemaName": "epw_gate"}]}
    payload = json.dumps(doc).encode()
    n = len(payload)
    head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                            bytes([0x80 | 126]) + n.to_bytes(2, "big"))
    mask = os.urandom(4)
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def _read_head(sock: socket.socket) -> tuple[bytes, bytes]:
    """Bytes up to and including the blank line, and what came after; RefusedError if none."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        if len(buf) > MAX_HEAD:
            raise RefusedError("request head too long")
        chunk = sock.recv(4096)
        if not chunk:
            raise RefusedError("closed before the request ended")
        buf += chunk
    end = buf.index(b"\r\n\r\n") + 4
    return buf[:end], buf[end:]


def _pump(src: socket.socket, dst: socket.socket) -> None:
    try:
        while data := src.recv(65536):
            dst.sendall(data)
    except OSError:
        pass
    finally:
        for s in (dst, src):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class Gate:
    """Listens on ``host:port`` (0: any) and passes checked clients to ``127.0.0.1:upstream``.
    ``refused`` counts the refused handshakes; :meth:`close` ends it."""

    def __init__(self, host: str, port: int, upstream: int, *, token: str | None,
                 origins: Sequence[str], secret: str) -> None:
        self.upstream = upstream
        self.token = token
        self.origins = tuple(origins)
        self.secret = secret
        self.refused = 0
        self.log: list[str] = []
        try:
            self.sock = socket.create_server((host, port), reuse_port=False)
        except OSError as err:
            raise LiveError(f"foxglove: cannot listen on ws://{host}:{port} ({err.strerror}); "
                            "choose another port (epw-live --port, epw-sil --live-port)") from None
        self.port = self.sock.getsockname()[1]
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="foxglove-gate", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _addr = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def _handle(self, conn: socket.socket) -> None:
        conn.settimeout(10.0)
        try:
            head, extra = _read_head(conn)
            out = check_handshake(head, token=self.token, origins=self.origins)
        except RefusedError as err:
            self.refused += 1
            self.log.append(str(err))
            body = f"refused: {err}\n".encode()
            try:
                conn.sendall(b"HTTP/1.1 403 Forbidden\r\nContent-Type: text/plain\r\n"
                             b"Connection: close\r\nContent-Length: " + str(len(body)).encode()
                             + b"\r\n\r\n" + body)
            except OSError:
                pass
            conn.close()
            return
        except OSError:
            conn.close()
            return
        try:
            up = socket.create_connection(("127.0.0.1", self.upstream), timeout=10.0)
            up.sendall(out + extra)
            reply, more = _read_head(up)
            conn.sendall(reply + more)
            if not reply.startswith(b"HTTP/1.1 101"):
                raise RefusedError("the server did not upgrade")
            up.sendall(gate_frame(self.secret))
        except (OSError, RefusedError):
            conn.close()
            return
        conn.settimeout(None)
        up.settimeout(None)
        back = threading.Thread(target=_pump, args=(up, conn), daemon=True)
        back.start()
        _pump(conn, up)
        back.join()
        conn.close()
        up.close()

    def close(self) -> None:
        self._closed.set()
        try:
            self.sock.close()
        except OSError:
            pass
