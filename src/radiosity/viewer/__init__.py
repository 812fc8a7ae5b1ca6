"""A local web viewer for exported lit meshes (``.glb``, or ``.gltf`` with embedded buffers).

:func:`serve` starts a small HTTP server in a background thread. It serves
exactly three things, and answers 404 to every other path:

- ``/`` (also ``/index.html``): the viewer page;
- ``/viewer.js``: its WebGL2 program (no third-party code, nothing from a CDN);
- ``/model.glb``: the model file, read from disk at each request, so a model
  exported again shows on reload.

It binds to 127.0.0.1 by default, answers only GET and HEAD, and refuses
requests whose ``Host`` header names another machine (a guard against DNS
rebinding: a web page elsewhere cannot read the model through a name that
resolves to this machine).
"""

from __future__ import annotations

import http.server
import threading
import webbrowser
from importlib import resources
from pathlib import Path

from ..errors import RadiosityError
from ..io.gltf import GLB_MAGIC

__all__ = ["serve", "serve_forever", "PAGES", "MODEL_PATH"]

MODEL_PATH = "/model.glb"
# URL path -> (file in static/, Content-Type)
PAGES = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
}
_LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def _static(name: str) -> bytes:
    return resources.files(__package__).joinpath("static", name).read_bytes()


def _check_model(path: Path) -> None:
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


class _Handler(http.server.BaseHTTPRequestHandler):
    server_version = "radiosity-viewer"
    sys_version = ""
    protocol_version = "HTTP/1.1"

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
    daemon_threads = True
    model_path: Path
    allowed_hosts: frozenset[str] | None
    thread: threading.Thread


def serve(glb_path, host: str = "127.0.0.1", port: int = 0, open_browser: bool = False):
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
        The file is missing or not glTF, or the address cannot be bound.
    """
    path = Path(glb_path)
    _check_model(path)
    try:
        server = _Server((host, int(port)), _Handler)
    except OSError as exc:
        raise RadiosityError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
    except (OverflowError, ValueError) as exc:
        raise RadiosityError(f"cannot serve on {host}:{port}: {exc}") from None
    server.model_path = path.resolve()
    bound_host, bound_port = server.server_address[:2]
    url_host = f"[{bound_host}]" if ":" in bound_host else bound_host
    if bound_host in ("127.0.0.1", "::1") or bound_host.startswith("127."):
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
