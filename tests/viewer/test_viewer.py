"""The local web viewer: its server, and the page drawn in headless Chromium."""

from __future__ import annotations

import http.client
import shutil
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
