"""The local web viewer: its server, and the page drawn in headless Chromium."""

from __future__ import annotations

import http.client
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from importlib import resources

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.io import load_scene
from radiosity.io.gltf import write_gltf
from radiosity.meshing import mesh_scene
from radiosity.viewer import serve


@pytest.fixture(scope="module")
def cornell_glb(tmp_path_factory):
    """The Cornell box with per-surface colours: radiance = 0.8 x reflectance."""
    mesh = mesh_scene(load_scene("cornell-box"), patches=300)
    vertex_surface = np.zeros(len(mesh.vertices), dtype=np.int64)
    for cell, s in zip(mesh.patches, mesh.patch_surface):
        vertex_surface[cell[cell >= 0]] = s
    radiance = 0.8 * mesh.reflectance[vertex_surface]
    path = tmp_path_factory.mktemp("viewer") / "cornell.glb"
    return write_gltf(path, mesh.vertices, mesh.patches, radiance, mesh.patch_surface,
                      mesh.surface_names)


@pytest.fixture(scope="module")
def server(cornell_glb):
    srv, url = serve(cornell_glb)
    yield srv, url
    srv.shutdown()
    srv.server_close()


def request(srv, method: str, path: str, host: str | None = None):
    addr, port = srv.server_address[:2]
    conn = http.client.HTTPConnection(addr, port, timeout=10)
    headers = {"Host": host} if host is not None else {}
    conn.request(method, path, headers=headers)
    resp = conn.getresponse()
    body = resp.read()
    conn.close()
    return resp.status, dict(resp.getheaders()), body


# --- the server -----------------------------------------------------------------

def test_binds_loopback_on_a_free_port(server):
    srv, url = server
    host, port = srv.server_address[:2]
    assert host == "127.0.0.1" and port > 0
    assert url == f"http://127.0.0.1:{port}/"
    assert srv.thread.is_alive() and srv.thread.daemon


def test_serves_the_page_and_the_model(server, cornell_glb):
    srv, _ = server
    status, headers, body = request(srv, "GET", "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert b'src="viewer.js"' in body
    assert request(srv, "GET", "/index.html")[2] == body
    status, headers, js = request(srv, "GET", "/viewer.js")
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    assert b"viewerSetView" in js
    status, headers, model = request(srv, "GET", "/model.glb")
    assert status == 200 and headers["Content-Type"] == "model/gltf-binary"
    assert model == cornell_glb.read_bytes()
    assert request(srv, "GET", "/model.glb?reload=1")[0] == 200
    status, headers, body = request(srv, "HEAD", "/model.glb")
    assert status == 200 and body == b"" and int(headers["Content-Length"]) == len(model)


@pytest.mark.parametrize("path", [
    "/favicon.ico", "/static/index.html", "/static/viewer.js", "/model.gltf", "/cornell.glb",
    "/../cornell.glb", "/%2e%2e/cornell.glb", "/viewer.js/", "/index.htm",
    "/__init__.py", "/etc/passwd",
])
def test_everything_else_is_404(server, path):
    assert request(server[0], "GET", path)[0] == 404


def test_only_get_and_head(server):
    for method in ("POST", "PUT", "DELETE"):
        assert request(server[0], method, "/model.glb")[0] == 405


def test_foreign_host_header_refused(server):
    srv, _ = server
    port = srv.server_address[1]
    assert request(srv, "GET", "/model.glb", host=f"evil.example:{port}")[0] == 403
    assert request(srv, "GET", "/model.glb", host=f"localhost:{port}")[0] == 200


def test_model_read_at_each_request(tmp_path, cornell_glb):
    path = tmp_path / "m.glb"
    shutil.copy(cornell_glb, path)
    srv, _ = serve(path)
    try:
        path.write_bytes(b"glTF" + b"\0" * 8)
        assert request(srv, "GET", "/model.glb")[2] == b"glTF" + b"\0" * 8
    finally:
        srv.shutdown()
        srv.server_close()


def test_bad_model_paths(tmp_path):
    with pytest.raises(RadiosityError, match="no such file"):
        serve(tmp_path / "missing.glb")
    (tmp_path / "scene.obj").write_text("v 0 0 0\n")
    with pytest.raises(RadiosityError, match=".glb or .gltf"):
        serve(tmp_path / "scene.obj")
    (tmp_path / "fake.glb").write_text("{}")
    with pytest.raises(RadiosityError, match="not a GLB"):
        serve(tmp_path / "fake.glb")


def test_port_in_use_is_a_clean_error(server, cornell_glb):
    port = server[0].server_address[1]
    with pytest.raises(RadiosityError, match="cannot serve"):
        serve(cornell_glb, port=port)


def test_static_files_are_package_data():
    static = resources.files("radiosity.viewer").joinpath("static")
    for name in ("index.html", "viewer.js"):
        assert static.joinpath(name).is_file()


def test_page_loads_nothing_from_elsewhere():
    static = resources.files("radiosity.viewer").joinpath("static")
    for name in ("index.html", "viewer.js"):
        text = static.joinpath(name).read_text()
        assert "http://" not in text and "https://" not in text and "//cdn" not in text


# --- hostile and careless clients -----------------------------------------------

def _handler_threads():
    return [t for t in threading.enumerate() if "process_request_thread" in t.name]


def _wait_handlers_done(deadline_s=5.0):
    end = time.monotonic() + deadline_s
    while _handler_threads() and time.monotonic() < end:
        time.sleep(0.02)
    assert not _handler_threads()


def _reset(sock):
    """Close with RST (SO_LINGER 0), as a client that goes away abruptly does."""
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    sock.close()


@pytest.fixture
def big_glb(tmp_path):
    path = tmp_path / "big.glb"
    path.write_bytes(b"glTF" + b"\0" * (16 << 20))        # larger than any socket buffer
    return path


def test_client_gone_mid_response_no_traceback(big_glb, capfd):
    srv, _ = serve(big_glb)
    addr, port = srv.server_address[:2]
    try:
        for _ in range(3):
            # goes away after the first bytes of a 16 MB response
            s = socket.create_connection((addr, port), timeout=5)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.sendall(f"GET /model.glb HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
            assert s.recv(16).startswith(b"HTTP/1.1 200")
            _reset(s)
            # goes away in the middle of its request
            s = socket.create_connection((addr, port), timeout=5)
            s.sendall(b"GET /model.glb HTTP/1.1\r\nHost: 127.0")
            time.sleep(0.05)
            _reset(s)
        _wait_handlers_done()
        assert request(srv, "GET", "/")[0] == 200            # still serving
    finally:
        srv.shutdown()
        srv.server_close()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Error" not in err, err
    assert len(err.splitlines()) <= 6


def test_idle_connections_time_out_and_threads_are_bounded(cornell_glb):
    srv, _ = serve(cornell_glb, idle_timeout=0.5, max_connections=4)
    addr, port = srv.server_address[:2]
    socks = []
    try:
        before = threading.active_count()
        for _ in range(40):
            socks.append(socket.create_connection((addr, port), timeout=5))
        time.sleep(0.3)                                     # let the server accept them all
        assert len(_handler_threads()) <= 4
        assert threading.active_count() <= before + 4
        # every connection is closed by the server: beyond the bound at once (503),
        # the idle ones after the timeout; none is held for ever
        start = time.monotonic()
        busy = 0
        for s in socks:
            data = b""
            while chunk := s.recv(4096):
                data += chunk
            busy += data.startswith(b"HTTP/1.1 503")
        assert time.monotonic() - start < 3.0
        assert busy >= 40 - 4
        _wait_handlers_done()
        assert request(srv, "GET", "/model.glb")[0] == 200   # usable again
    finally:
        for s in socks:
            s.close()
        srv.shutdown()
        srv.server_close()


def test_slow_request_is_dropped(cornell_glb):
    """One byte every 0.1 s never lets a read time out; the request deadline does."""
    import select

    srv, _ = serve(cornell_glb, idle_timeout=0.5)
    addr, port = srv.server_address[:2]
    s = socket.create_connection((addr, port), timeout=5)
    try:
        start, dropped = time.monotonic(), False
        payload = b"GET / HTTP/1.1\r\nX-Slow: " + b"x" * 1000
        for byte in payload:
            try:
                if select.select([s], [], [], 0)[0] and s.recv(1) == b"":
                    dropped = True                      # the server closed it
                else:
                    s.send(bytes([byte]))
            except OSError:                             # reset or broken pipe
                dropped = True
            if dropped or time.monotonic() - start > 4:
                break
            time.sleep(0.1)
        assert dropped and time.monotonic() - start < 2.0
        _wait_handlers_done()
    finally:
        s.close()
        srv.shutdown()
        srv.server_close()


def test_keep_alive_connection_serves_several_requests(cornell_glb):
    srv, _ = serve(cornell_glb, idle_timeout=2)
    try:
        addr, port = srv.server_address[:2]
        conn = http.client.HTTPConnection(addr, port, timeout=5)
        for path in ("/", "/viewer.js", "/model.glb"):
            conn.request("GET", path)
            resp = conn.getresponse()
            resp.read()
            assert resp.status == 200
        conn.close()
    finally:
        srv.shutdown()
        srv.server_close()


@pytest.mark.parametrize("value", [0, -1, 0.0])
def test_bad_limits_refused(cornell_glb, value):
    with pytest.raises(RadiosityError):
        serve(cornell_glb, max_connections=value)
    with pytest.raises(RadiosityError):
        serve(cornell_glb, idle_timeout=value)


def _can_bind_ipv6_loopback() -> bool:
    if not socket.has_ipv6:
        return False
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as s:
            s.bind(("::1", 0))
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _can_bind_ipv6_loopback(), reason="cannot bind ::1 here")
@pytest.mark.parametrize("host", ["::1", "[::1]"])
def test_serves_on_ipv6_loopback(cornell_glb, host):
    srv, url = serve(cornell_glb, host=host)
    try:
        port = srv.server_address[1]
        assert srv.address_family == socket.AF_INET6
        assert url == f"http://[::1]:{port}/"
        status, _, body = request(srv, "GET", "/model.glb")   # Host: [::1]:port
        assert status == 200 and body == cornell_glb.read_bytes()
        # still loopback only: a foreign Host header is refused
        assert request(srv, "GET", "/model.glb", host=f"evil.example:{port}")[0] == 403
        assert request(srv, "GET", "/model.glb", host=f"localhost:{port}")[0] == 200
    finally:
        srv.shutdown()
        srv.server_close()


@pytest.mark.skipif(not _can_bind_ipv6_loopback(), reason="cannot bind ::1 here")
def test_ipv4_mapped_loopback_keeps_the_host_guard(cornell_glb):
    try:
        srv, _ = serve(cornell_glb, host="::ffff:127.0.0.1")
    except RadiosityError:
        pytest.skip("cannot bind ::ffff:127.0.0.1 here")
    try:
        port = srv.server_address[1]
        assert srv.allowed_hosts is not None
        assert request(srv, "GET", "/model.glb", host=f"evil.example:{port}")[0] == 403
        assert request(srv, "GET", "/model.glb", host=f"127.0.0.1:{port}")[0] == 200
    finally:
        srv.shutdown()
        srv.server_close()


def test_bad_host_is_a_clean_error(cornell_glb):
    for host in ("[::1", "no such host.invalid", "::1::2"):
        with pytest.raises(RadiosityError, match="cannot serve"):
            serve(cornell_glb, host=host)


# --- `radiosity view` ------------------------------------------------------------

def _view(*args):
    return subprocess.Popen([sys.executable, "-m", "radiosity", "view", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "40"})


@pytest.mark.cli
@pytest.mark.parametrize("name", ["box.gltf", "box.GLB", "a[bold]b.glb"])
def test_view_command_serves_glb_and_gltf(tmp_path, cornell_glb, name):
    model = tmp_path / name
    if name.endswith(".gltf"):
        model.write_text('{"asset": {"version": "2.0"}}')
    else:
        shutil.copy(cornell_glb, model)
    p = _view(model, "--no-browser")
    try:
        text = ""
        end = time.monotonic() + 60
        while time.monotonic() < end and not re.search(r"http://\S+/", text):
            line = p.stderr.readline()
            if not line:
                break
            text += line
        m = re.search(r"http://([^/\s]+):(\d+)/", text)
        assert m, text
        assert str(model) in text                           # printed as it is (no markup)
        conn = http.client.HTTPConnection(m.group(1), int(m.group(2)), timeout=10)
        conn.request("GET", "/model.glb")
        resp = conn.getresponse()
        assert resp.status == 200 and resp.read() == model.read_bytes()
        conn.close()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
        assert p.returncode == 0, text + err
        assert "Traceback" not in text + err
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()


@pytest.mark.cli
def test_view_command_refuses_what_the_module_refuses(tmp_path):
    (tmp_path / "scene.obj").write_text("v 0 0 0\n")
    p = _view(tmp_path / "scene.obj", "--no-browser")
    _, err = p.communicate(timeout=60)
    assert p.returncode == 1 and "Traceback" not in err
    assert ".glb or .gltf" in err


# --- the page in headless Chromium ----------------------------------------------

def _masks(image: np.ndarray):
    rgb = image[..., :3].astype(np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    red = (r > 90) & (r > 1.8 * g) & (r > 1.8 * b)
    green = (g > 70) & (g > 1.3 * r) & (g > 1.3 * b)
    white = (np.min(rgb, axis=2) > 120) & (np.ptp(rgb, axis=2) < 40)
    return red, green, white


@pytest.fixture(scope="module")
def screenshots(cornell_glb, tmp_path_factory, screenshot):
    from PIL import Image

    out = tmp_path_factory.mktemp("shots")
    front, back = out / "front.png", out / "back.png"
    report = screenshot(cornell_glb, {"0,0,1": front, "180,0,1": back}, size="640x480")
    return report, np.asarray(Image.open(front).convert("RGB")), \
        np.asarray(Image.open(back).convert("RGB"))


@pytest.mark.slow
@pytest.mark.browser
def test_page_is_ready_and_drew_something(screenshots):
    report, front, _ = screenshots
    assert report["title"] == "radiosity viewer: ready"
    assert report["info"]["draws"] == 8 and report["info"]["colourSource"] == ["_RADIANCE"]
    assert front.shape == (480, 640, 3)
    assert front.std() > 20                                  # not one flat colour
    background = np.all(np.abs(front.astype(int) - front[-1, -1].astype(int)) <= 2, axis=2)
    assert 0.05 < background.mean() < 0.9


@pytest.mark.slow
@pytest.mark.browser
def test_front_view_red_left_green_right(screenshots):
    """From -z looking +z with y up, +x (the red wall, x = 555) is on the left."""
    _, front, _ = screenshots
    red, green, white = _masks(front)
    w = front.shape[1]
    left, right = slice(0, w // 2), slice(w // 2, w)
    assert red.mean() > 0.02 and green.mean() > 0.02
    assert red[:, left].sum() > 20 * max(red[:, right].sum(), 1)
    assert green[:, right].sum() > 20 * max(green[:, left].sum(), 1)
    # the back wall and floor, white, fill the middle
    h = front.shape[0]
    assert white[h // 3:2 * h // 3, 2 * w // 5:3 * w // 5].mean() > 0.9
    # the red wall lies left of the green one, row by row
    cols = np.arange(w)
    for row in range(h // 3, 2 * h // 3, 20):
        if red[row].any() and green[row].any():
            assert cols[red[row]].max() < cols[green[row]].min()


@pytest.mark.slow
@pytest.mark.browser
def test_back_view_sees_inside_through_the_culled_back_wall(screenshots):
    """From +z the back wall faces away and is culled: the walls swap sides."""
    _, _, back = screenshots
    red, green, _ = _masks(back)
    w = back.shape[1]
    left, right = slice(0, w // 2), slice(w // 2, w)
    assert red.mean() > 0.01 and green.mean() > 0.01
    assert red[:, right].sum() > 20 * max(red[:, left].sum(), 1)
    assert green[:, left].sum() > 20 * max(green[:, right].sum(), 1)


@pytest.mark.slow
@pytest.mark.browser
def test_textured_export_is_drawn_from_its_texture_with_sharp_squares(tmp_path, screenshot):
    """A sunlit checkerboard wall of 4 patches: the viewer shows the squares, not patch means."""
    from PIL import Image

    import radiosity
    from radiosity.lights import DirectionalLight
    from radiosity.scene import Camera, Material, Scene, Surface

    c = np.arange(64) * 4 // 64
    tex = np.full((64, 64, 3), 0.05, np.float32)
    tex[(c[:, None] + c[None, :]) % 2 == 0] = 0.9
    # the wall z = 0 facing -z, towards the viewer's default camera
    wall = Surface.from_polygons("wall", "wall", [[(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)]])
    wall.uv = np.array([(1, 0), (1, 1), (0, 1), (0, 0)], float)
    scene = Scene([wall], {"wall": Material("wall", diffuse=1.0, texture=tex)},
                  lights=(DirectionalLight((0, 0, 1), 3.0),))
    cam = Camera((0.5, 0.5, -2), (0.5, 0.5, 0), (0, 1, 0), 40, 16, 16)
    result = radiosity.run(scene, radiosity.Settings(patches=4, camera=cam, spp=1))
    glb = radiosity.export(result, tmp_path / "wall.glb")[0]
    shot = tmp_path / "wall.png"
    report = screenshot(glb, {"0,0,1": shot}, size="320x240", query="?ui=0")
    assert report["title"] == "radiosity viewer: ready"
    assert report["info"]["colourSource"] == ["albedo x _IRRADIANCE"]
    assert report["info"]["textures"] == 1
    grey = np.asarray(Image.open(shot).convert("L")).astype(int)
    background = np.abs(grey - grey[0, 0]) <= 2
    wall_px = grey[~background]
    # 0.9 and 0.05 x 3 / pi, sRGB encoded: about 236 and 62; patch means would be ~180
    assert np.mean(wall_px > 200) > 0.3 and np.mean(wall_px < 100) > 0.3


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.parametrize("lamps", [1, 8])      # 2 groups: mixed in the shader; 9: on the CPU
def test_light_group_sliders_mix_as_the_export_of_that_mix(tmp_path, screenshot, lamps):
    """The viewer's group strengths (?strengths=) show what an export of that mix shows."""
    from PIL import Image

    import radiosity
    from radiosity.lights import PointLight
    from radiosity.studies.relighting import export_basis, solve_basis

    sc = radiosity.load("cornell-box")
    sc.lights = tuple(PointLight((100 + 45 * k, 420, 220), 3e4 / lamps, name=f"lamp{k}")
                      for k in range(lamps))
    basis = solve_basis(sc, radiosity.Settings(patches=60, spp=1, discontinuities=False))
    strengths = {"light": 0.25, **{f"lamp{k}": 2 - 0.1 * k for k in range(lamps)}}
    both, mixed = export_basis(basis, tmp_path / "both.glb"), \
        export_basis(basis, tmp_path / "mixed.glb", strengths)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    query = ",".join(f"{strengths[n]:g}" for n in basis.names)
    report = screenshot(both, {"0,0,1": a}, query=f"?ui=0&strengths={query}")
    assert report["info"]["groups"] == basis.names == ["light", *(f"lamp{k}" for k in range(lamps))]
    assert report["info"]["colourSource"] == ["light groups"]
    screenshot(mixed, {"0,0,1": b}, query="?ui=0")
    one, two = (np.asarray(Image.open(p).convert("RGB"), dtype=int) for p in (a, b))
    assert np.abs(one - two).max() <= 2
    # every group at 0: the room is black where the surfaces are, lit ones before
    dark = tmp_path / "dark.png"
    screenshot(both, {"0,0,1": dark}, query="?ui=0&strengths=" + ",".join(["0"] * len(strengths)))
    dark = np.asarray(Image.open(dark).convert("RGB"), dtype=int)
    h, w = dark.shape[:2]
    centre = (slice(h // 3, 2 * h // 3), slice(w // 3, 2 * w // 3))
    assert dark[centre].max() <= 2 and one[centre].mean() > 30
