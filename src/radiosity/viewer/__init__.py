"""A local web viewer for exported lit meshes (``.glb``, or ``.gltf`` with embedded buffers).

:func:`serve` starts a small HTTP server in a background thread. It serves
exactly three things, and answers 404 to every other path:

- ``/`` (also ``/index.html``): the viewer page;
- ``/viewer.js``: its WebGL2 program (no third-party code, nothing from a CDN);
- ``/model.glb``: the model file, read from disk at each request, so a model
  exported again shows on reload.

It binds to 127.0.0.1 by default (an IPv6 literal such as ``::1`` or
``[::1]`` binds an IPv6 socket), answers only GET and HEAD, and refuses
requests whose ``Host`` header names another machine (a guard against DNS
rebinding: a web page elsewhere cannot read the model through a name that
resolves to this machine).

Careless or hostile clients cost little: a connection idle for
``idle_timeout`` seconds, or whose request is not all there within that time,
is closed, at most ``max_connections`` are served at
once (one thread each; the ones beyond get ``503`` and are closed at once),
and a client that goes away mid-response is no error (nothing on stderr).
"""

from __future__ import annotations

import http.server
import io
import ipaddress
import socket
import socketserver
import sys
import threading
import time
import webbrowser
from importlib import resources
from pathlib import Path

from ..errors import RadiosityError
from ..io.gltf import GLB_MAGIC

__all__ = [
    "IDLE_TIMEOUT",
    "MAX_CONNECTIONS",
    "MODEL_PATH",
    "PAGES",
    "check_model",
    "serve",
    "serve_forever",
]

MODEL_PATH = "/model.glb"
# URL path -> (file in static/, Content-Type)
PAGES = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
}
_LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
IDLE_TIMEOUT = 10.0     # seconds a connection may wait between (or inside) requests
MAX_CONNECTIONS = 32    # connections served at once, one thread each (a browser opens ~6)
# what a client going away looks like on our side: not the server's error
_CLIENT_GONE = (ConnectionError, TimeoutError)
_BUSY = (b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
         b"Content-Length: 22\r\nRetry-After: 1\r\nConnection: close\r\n\r\n"
         b"503 busy, try again.\r\n")


def _static(name: str) -> bytes:
    return resources.files(__package__).joinpath("static", name).read_bytes()


def check_model(path) -> None:
    """Raise a one-line :class:`RadiosityError` unless ``path`` is a file the viewer shows.

    The one check of a model file, shared by :func:`serve` and ``radiosity view``:
    an existing ``.glb`` (with the GLB magic) or ``.gltf`` (suffix in any case).
    """
    path = Path(path)
    if not path.is_file():
        raise RadiosityError(f"{path}: no such file")
    if path.suffix.lower() not in (".glb", ".gltf"):
        raise RadiosityError(f"{path}: the viewer shows .glb or .gltf files, not "
                             f"'{path.suffix or '(none)'}'")
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise RadiosityError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if path.suffix.lower() == ".glb" and head != GLB_MAGIC:
        raise RadiosityError(f"{path}: not a GLB file (bad magic {head!r})")


class _DeadlineReader(io.RawIOBase):
    """The socket's reads, failing with TimeoutError once ``deadline`` has passed.

    The socket timeout alone bounds each read, so a client that sends one byte
    every few seconds could hold its thread for ever; the deadline bounds the
    whole request.
    """

    def __init__(self, sock):
        self.sock = sock
        self.deadline: float | None = None

    def readable(self):
        return True

    def readinto(self, b):
        if self.deadline is not None:
            left = self.deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("request not complete in time")
            self.sock.settimeout(left)
        return self.sock.recv_into(b)


class _Handler(http.server.BaseHTTPRequestHandler):
    server_version = "radiosity-viewer"
    sys_version = ""
    protocol_version = "HTTP/1.1"

    def setup(self):
        self.timeout = self.server.idle_timeout      # StreamRequestHandler applies it
        super().setup()
        self.rfile.close()
        self._reader = _DeadlineReader(self.connection)
        self.rfile = io.BufferedReader(self._reader)

    def handle_one_request(self):
        # the request line and headers must all arrive within idle_timeout of the
        # connection going idle (a GET or HEAD has no body to read after them)
        self._reader.deadline = time.monotonic() + self.timeout
        super().handle_one_request()

    def parse_request(self):
        ok = super().parse_request()
        self._reader.deadline = None                 # read; the answer gets the full timeout
        self.connection.settimeout(self.timeout)
        return ok

    def handle(self):
        try:
            super().handle()
        except _CLIENT_GONE:                         # the client went away: not our error
            self.close_connection = True

    def log_message(self, format, *args):      # quiet: the CLI prints the URL only
        pass

    def _host_allowed(self) -> bool:
        allowed = self.server.allowed_hosts
        if allowed is None:
            return True
        host = (self.headers.get("Host") or "").strip().lower()
        return host in allowed

    def _send(self, status: int, body: bytes, content_type: str, head: bool) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        if content_type.startswith("text/html"):
            self.send_header("Content-Security-Policy",
                             "default-src 'self'; script-src 'self'; style-src 'self' "
                             "'unsafe-inline'; img-src 'self' blob: data:; "
                             "connect-src 'self'; object-src 'none'; base-uri 'none'; "
                             "frame-ancestors 'none'")
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _error(self, status: int, message: str, head: bool) -> None:
        self._send(status, (message + "\n").encode("utf-8"), "text/plain; charset=utf-8", head)

    def _get(self, head: bool) -> None:
        if not self._host_allowed():
            self._error(403, "403 forbidden: unexpected Host header", head)
            return
        path = self.path.split("?", 1)[0].split("#", 1)[0]
        if path == MODEL_PATH:
            try:
                body = self.server.model_path.read_bytes()
            except OSError:
                self._error(404, "404 model file is gone", head)
                return
            self._send(200, body, "model/gltf-binary", head)
        elif path in PAGES:
            name, content_type = PAGES[path]
            self._send(200, _static(name), content_type, head)
        else:
            self._error(404, "404 not found", head)

    def do_GET(self):
        self._get(head=False)

    def do_HEAD(self):
        self._get(head=True)

    def _refuse(self):
        self.send_response(405)
        self.send_header("Allow", "GET, HEAD")
        self.send_header("Content-Length", "0")
        self.end_headers()

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse


class _Server(http.server.ThreadingHTTPServer):
    """A thread per connection, at most ``max_connections`` of them; no tracebacks."""

    daemon_threads = True
    request_queue_size = 64                 # the listen backlog: a burst waits, not refused
    model_path: Path
    allowed_hosts: frozenset[str] | None
    thread: threading.Thread

    def __init__(self, address, handler, *, family=socket.AF_INET,
                 idle_timeout=IDLE_TIMEOUT, max_connections=MAX_CONNECTIONS):
        self.address_family = family
        self.idle_timeout = idle_timeout
        self.max_connections = max_connections
        self._slots = threading.BoundedSemaphore(max_connections)
        super().__init__(address, handler)

    def server_bind(self):
        # HTTPServer.server_bind also asks the resolver for the host's FQDN, which
        # may wait on DNS; nothing here uses server_name
        socketserver.TCPServer.server_bind(self)
        host, port = self.server_address[:2]
        self.server_name, self.server_port = host, port

    def process_request(self, request, client_address):
        if not self._slots.acquire(blocking=False):  # full: refuse now, hold no thread
            try:
                request.setblocking(False)
                request.send(_BUSY)
            except OSError:
                pass
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self._slots.release()
            self.shutdown_request(request)
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()

    def handle_error(self, request, client_address):
        exc = sys.exc_info()[1]
        if isinstance(exc, _CLIENT_GONE):
            return
        # one line, never a traceback (a failure here is no reason to stop serving)
        print(f"radiosity viewer: error serving {client_address[0]}: "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)


def _bind_address(host: str):
    """``(address family, host to bind)`` for ``host``: IPv6 for an IPv6 literal, bracketed or not."""
    name = host.strip()
    bare = name[1:-1] if name.startswith("[") and name.endswith("]") else name
    try:
        ip = ipaddress.ip_address(bare.split("%", 1)[0])
    except ValueError:
        if bare is not name:
            raise RadiosityError(f"cannot serve on {host}: not an IPv6 address") from None
        return socket.AF_INET, name         # a name: resolved as IPv4, as before
    if ip.version == 6:
        return socket.AF_INET6, bare
    return socket.AF_INET, bare


def _is_loopback(host: str) -> bool:
    """127.0.0.0/8, ::1, or IPv4-mapped loopback (::ffff:127.0.0.1 accepts 127.0.0.1)."""
    try:
        ip = ipaddress.ip_address(host.split("%", 1)[0])
    except ValueError:
        return False
    mapped = getattr(ip, "ipv4_mapped", None)
    return ip.is_loopback or (mapped is not None and mapped.is_loopback)


def serve(glb_path, host: str = "127.0.0.1", port: int = 0, open_browser: bool = False, *,
          idle_timeout: float = IDLE_TIMEOUT, max_connections: int = MAX_CONNECTIONS):
    """Serve the viewer for one model file in a background thread.

    Parameters
    ----------
    glb_path : str or Path
        A ``.glb`` file, or a ``.gltf`` whose buffers are embedded ``data:``
        URIs (the viewer fetches nothing else). It is served as ``/model.glb``.
    host : str, default "127.0.0.1"
        Address to bind. Anything other than a loopback address exposes the
        model to the network; the Host-header guard is then off.
    port : int, default 0
        0 picks a free port.
    open_browser : bool, default False
        Open the page in the default web browser.
    idle_timeout : float, default 10
        Seconds a connection may stay silent (between keep-alive requests, or
        in the middle of one), and the most a request's line and headers may
        take to arrive, before the server closes it.
    max_connections : int, default 32
        Connections served at once, one thread each; one more is answered
        ``503`` and closed at once, so idle clients cannot pile up threads.

    Returns
    -------
    (server, url)
        ``server`` is a :class:`http.server.ThreadingHTTPServer` already
        serving in the daemon thread ``server.thread``; stop it with
        ``server.shutdown(); server.server_close()``. ``url`` is the page's
        address, e.g. ``http://127.0.0.1:8123/``.

    Raises
    ------
    RadiosityError
        The file is missing or not glTF, the address cannot be bound, or a
        limit is not positive.
    """
    path = Path(glb_path)
    check_model(path)
    if isinstance(max_connections, bool) or not (isinstance(max_connections, int)
                                                   and max_connections >= 1):
        raise RadiosityError(f"max_connections must be a positive integer, not {max_connections!r}")
    if not (isinstance(idle_timeout, (int, float)) and 0 < idle_timeout < float("inf")):
        raise RadiosityError(f"idle_timeout must be a positive number of seconds, "
                             f"not {idle_timeout!r}")
    family, bind_host = _bind_address(str(host))
    where = f"[{bind_host}]:{port}" if family == socket.AF_INET6 else f"{bind_host}:{port}"
    try:
        server = _Server((bind_host, int(port)), _Handler, family=family,
                         idle_timeout=float(idle_timeout), max_connections=max_connections)
    except OSError as exc:
        raise RadiosityError(f"cannot serve on {where}: {exc.strerror or exc}") from None
    except (OverflowError, ValueError, TypeError) as exc:
        raise RadiosityError(f"cannot serve on {where}: {exc}") from None
    server.model_path = path.resolve()
    bound_host, bound_port = server.server_address[:2]
    url_host = f"[{bound_host}]" if ":" in bound_host else bound_host
    if _is_loopback(bound_host):
        server.allowed_hosts = frozenset(
            [f"{name}:{bound_port}" for name in (*_LOOPBACK_NAMES, url_host)])
    else:
        server.allowed_hosts = None
    url = f"http://{url_host}:{bound_port}/"
    # a short poll interval makes shutdown() quick (it waits for the next poll)
    server.thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1},
                                     name="radiosity-viewer", daemon=True)
    server.thread.start()
    if open_browser:
        webbrowser.open(url)
    return server, url


def serve_forever(glb_path, host: str = "127.0.0.1", port: int = 0,
                  open_browser: bool = True, echo=print) -> None:
    """Serve until Ctrl-C, for the command line: ``echo`` gets the URL line."""
    server, url = serve(glb_path, host=host, port=port, open_browser=open_browser)
    echo(f"viewing {glb_path} at {url} (Ctrl-C to stop)")
    try:
        while server.thread.is_alive():
            server.thread.join(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
        server.server_close()
