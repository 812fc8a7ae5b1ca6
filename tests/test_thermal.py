"""Radiative exchange between grey surfaces against closed forms and the energy balance."""

import subprocess
import sys

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.formfactors.closed_forms import parallel_rectangles
from radiosity.scene import Material, Scene, Surface
from radiosity.studies.thermal import SIGMA, parse_spec, thermal

REL = 5e-3          # the tolerance against closed forms


def _scene(**polys):
    return Scene([Surface.from_polygons(n, "m", p) for n, p in polys.items()],
                 {"m": Material("m")})


def _square_z(s, z, up):
    p = np.array([[0, 0, z], [s, 0, z], [s, s, z], [0, s, z]], float)
    return p if up else p[::-1]


def _plates(s=1.0, c=0.5):
    return _scene(lower=[_square_z(s, 0, True)], upper=[_square_z(s, c, False)])


def _box(a=1.0, c=0.6):
    """a x a x c box, faces inward: floor, ceiling, and the four walls as one surface."""
    walls = [np.array([[0, 0, 0], [0, 0, c], [a, 0, c], [a, 0, 0]], float),
             np.array([[0, a, 0], [a, a, 0], [a, a, c], [0, a, c]], float),
             np.array([[0, 0, 0], [0, a, 0], [0, a, c], [0, 0, c]], float),
             np.array([[a, 0, 0], [a, 0, c], [a, a, c], [a, a, 0]], float)]
    return _scene(floor=[_square_z(a, 0, True)], ceiling=[_square_z(a, c, False)], walls=walls)


def _icosahedron(r, inward):
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]])
    v *= r / np.linalg.norm(v[0])
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    outward = np.einsum("ij,ij->i", n, v[f].mean(axis=1)) > 0
    f = np.where(outward[:, None], f, f[:, ::-1])
    return v, (f[:, ::-1] if inward else f)


def _spheres():
    """Concentric regular icosahedra (radii 1 and 2): every facet alike, so J is uniform
    on each, and the inner one is convex: F_12 = 1 exactly."""
    vi, fi = _icosahedron(1.0, inward=False)
    vo, fo = _icosahedron(2.0, inward=True)
    return Scene([Surface.from_triangles("inner", "m", vi, fi),
                  Surface.from_triangles("outer", "m", vo, fo)], {"m": Material("m")})


def _spheres_q(T1, T2, e1, e2, A1, A2):
    return SIGMA * (T1 ** 4 - T2 ** 4) / (1 / e1 + A1 / A2 * (1 / e2 - 1))


def test_finite_parallel_plates_with_surroundings_match_the_network():
    # one patch per plate: the network's uniform radiosity holds exactly
    s, c, T1, T2, Ta, e1, e2 = 1.0, 0.5, 800.0, 400.0, 300.0, 0.7, 0.4
    r = thermal(_plates(s, c), {"lower": dict(emissivity=e1, temperature=T1),
                                "upper": dict(emissivity=e2, temperature=T2)},
                method="exact", max_edge=10, ambient_temperature=Ta)
    F = parallel_rectangles(s, s, c)
    A = s * s
    Eb1, Eb2, Eba = (SIGMA * T ** 4 for T in (T1, T2, Ta))
    # J_i = e_i Eb_i + (1 - e_i) (F J_other + (1 - F) Eb_a)
    M = np.array([[1, -(1 - e1) * F], [-(1 - e2) * F, 1]])
    b = np.array([e1 * Eb1 + (1 - e1) * (1 - F) * Eba, e2 * Eb2 + (1 - e2) * (1 - F) * Eba])
    J1, J2 = np.linalg.solve(M, b)
    q1 = e1 / (1 - e1) * (Eb1 - J1)
    q2 = e2 / (1 - e2) * (Eb2 - J2)
    assert r.flux[0] == pytest.approx(q1, rel=REL)
    assert r.flux[1] == pytest.approx(q2, rel=REL)
    assert r.heat.sum() == pytest.approx(r.ambient_heat, rel=1e-6)
    assert r.area == pytest.approx([A, A])


def test_black_plates_on_a_fine_mesh_exchange_A_F_sigma_dT4():
    # black surfaces: J = sigma T^4 everywhere, so the closed form holds for any mesh
    s, c, T1, T2 = 1.0, 0.5, 700.0, 350.0
    r = thermal(_plates(s, c), {"lower": dict(emissivity=1.0, temperature=T1),
                                "upper": dict(emissivity=1.0, temperature=T2)},
                method="exact", max_edge=0.2, ambient_temperature=0.0)
    F = parallel_rectangles(s, s, c)
    assert r.n_patches > 2
    assert r.flux[0] == pytest.approx(SIGMA * (T1 ** 4 - F * T2 ** 4), rel=REL)
    assert r.flux[1] == pytest.approx(SIGMA * (T2 ** 4 - F * T1 ** 4), rel=REL)


def test_concentric_spheres_match_the_two_surface_enclosure():
    T1, T2, e1, e2 = 600.0, 300.0, 0.6, 0.3
    r = thermal(_spheres(), {"inner": dict(emissivity=e1, temperature=T1),
                             "outer": dict(emissivity=e2, temperature=T2)},
                method="exact", max_edge=10)
    A1, A2 = r.area
    assert A2 == pytest.approx(4 * A1)
    q1 = _spheres_q(T1, T2, e1, e2, A1, A2)
    assert r.flux[0] == pytest.approx(q1, rel=REL)
    assert r.heat[1] == pytest.approx(-q1 * A1, rel=REL)


def _prism(r, n, length, outward):
    """The n side faces of a regular n-gon prism of circumradius r along z, facing out or in."""
    a = 2 * np.pi * np.arange(n) / n
    p = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    quads = [[(*p[k], 0.0), (*p[(k + 1) % n], 0.0), (*p[(k + 1) % n], length), (*p[k], length)]
             for k in range(n)]
    return [q if outward else q[::-1] for q in quads]


def _annulus_caps(r1, r2, n, length):
    """The two end rings between the prisms, facing into the gap."""
    a = 2 * np.pi * np.arange(n) / n
    pi_, po = (np.stack([r * np.cos(a), r * np.sin(a)], axis=1) for r in (r1, r2))
    out = []
    for z, up in ((0.0, True), (length, False)):
        for k in range(n):
            k1 = (k + 1) % n
            q = [(*pi_[k], z), (*po[k], z), (*po[k1], z), (*pi_[k1], z)]
            out.append(q if up else q[::-1])
    return out


@pytest.mark.slow
def test_long_concentric_cylinders_match_the_infinite_two_surface_enclosure():
    # regular 16-gon prisms r = 1 and 2, ten outer radii long, the gap closed at both ends
    # by re-radiating rings; similar polygons: A1 / A2 = r1 / r2 as for circles. The rings'
    # effect shrinks with the length (-0.34% here, -0.19% at twice the length, 24-gons)
    n, length = 16, 20.0
    T1, T2, e1, e2 = 1000.0, 500.0, 0.6, 0.3
    sc = Scene([Surface.from_polygons("inner", "m", _prism(1.0, n, length, True)),
                Surface.from_polygons("outer", "m", _prism(2.0, n, length, False)),
                Surface.from_polygons("ends", "m", _annulus_caps(1.0, 2.0, n, length))],
               {"m": Material("m")})
    r = thermal(sc, {"inner": dict(emissivity=e1, temperature=T1),
                     "outer": dict(emissivity=e2, temperature=T2),
                     "ends": dict(emissivity=0.5, flux=0.0)}, method="exact", max_edge=5)
    inner = r.surfaces.index("inner")
    assert r.flux[inner] == pytest.approx(_spheres_q(T1, T2, e1, e2, 1.0, 2.0), rel=REL)
    assert r.relative_balance < 1e-6


def test_given_flux_gets_the_temperature_that_delivers_it():
    T1, T2, e1, e2 = 600.0, 300.0, 0.6, 0.3
    sc = _spheres()
    probe = thermal(sc, {"inner": dict(emissivity=e1, temperature=T1),
                         "outer": dict(emissivity=e2, temperature=T2)}, method="exact",
                    max_edge=10)
    A1, A2 = probe.area
    q1 = _spheres_q(T1, T2, e1, e2, A1, A2)
    r = thermal(sc, {"inner": dict(emissivity=e1, flux=q1),
                     "outer": dict(emissivity=e2, temperature=T2)}, method="exact", max_edge=10)
    assert r.flux[0] == pytest.approx(q1, rel=1e-9)
    assert r.temperature[0] == pytest.approx(T1, rel=REL)
    assert r.temperature[1] == T2


def test_reradiating_box_walls_match_the_three_surface_network():
    # floor and ceiling at fixed T, the walls re-radiating (q = 0): Incropera's network
    a, c, T1, T2, e1, e2 = 1.0, 0.6, 1000.0, 500.0, 0.8, 0.5
    r = thermal(_box(a, c), {"floor": dict(emissivity=e1, temperature=T1),
                             "ceiling": dict(emissivity=e2, temperature=T2),
                             "walls": dict(emissivity=0.3, flux=0.0)},
                method="exact", max_edge=10)
    A1 = A2 = a * a
    F12 = parallel_rectangles(a, a, c)
    F13 = F23 = 1 - F12
    R1, R2 = (1 - e1) / (e1 * A1), (1 - e2) / (e2 * A2)
    R_eq = 1 / (A1 * F12 + 1 / (1 / (A1 * F13) + 1 / (A2 * F23)))
    Q1 = SIGMA * (T1 ** 4 - T2 ** 4) / (R1 + R_eq + R2)
    names = r.surfaces
    floor, ceiling, walls = (names.index(n) for n in ("floor", "ceiling", "walls"))
    assert r.heat[floor] == pytest.approx(Q1, rel=REL)
    assert r.heat[ceiling] == pytest.approx(-Q1, rel=REL)
    assert abs(r.heat[walls]) < 1e-9 * Q1
    # the re-radiating walls sit at J3 = (J1 + J2) / 2 by the network's symmetry here
    J1 = SIGMA * T1 ** 4 - Q1 * R1
    J2 = SIGMA * T2 ** 4 + Q1 * R2
    w = (A1 * F13) / (A1 * F13 + A2 * F23)
    assert r.temperature[walls] == pytest.approx(((w * J1 + (1 - w) * J2) / SIGMA) ** 0.25,
                                                 rel=REL)


@pytest.mark.parametrize("method", ["hemicube", "exact"])
def test_closed_enclosure_conserves_energy(method):
    r = thermal(_box(), {"floor": dict(emissivity=0.9, temperature=900.0),
                         "ceiling": dict(emissivity=1.0, flux=-2000.0),
                         "walls": dict(emissivity=0.25, temperature=450.0)},
                method=method, max_edge=0.25)
    assert r.n_patches > 40
    assert r.relative_balance < 1e-6
    assert r.flux[1] == pytest.approx(-2000.0, rel=1e-9)


def test_open_scene_balances_with_the_surroundings():
    r = thermal(_plates(), {"lower": dict(emissivity=0.5, temperature=500.0),
                            "upper": dict(emissivity=0.8, flux=100.0)},
                method="hemicube", max_edge=0.25, ambient_temperature=290.0)
    assert r.relative_balance < 1e-6
    assert abs(r.ambient_heat) > 0


def test_open_scene_without_surroundings_is_refused():
    with pytest.raises(RadiosityError, match="open"):
        thermal(_plates(), {"lower": dict(emissivity=0.5, temperature=500.0),
                            "upper": dict(emissivity=0.8, temperature=300.0)},
                method="exact", max_edge=10)


@pytest.mark.parametrize("text, says", [
    ("surface,emissivity,temperature_K\nfloor,0.5,300\n", "header"),
    ("surface,emissivity,temperature_K,flux_W_m2\nfloor,0,300,\n", "row 2 (floor): emissivity"),
    ("surface,emissivity,temperature_K,flux_W_m2\nfloor,0.5,300,10\n", "row 2 (floor): give exactly one"),
    ("surface,emissivity,temperature_K,flux_W_m2\nfloor,0.5,,\n", "row 2 (floor): give exactly one"),
    ("surface,emissivity,temperature_K,flux_W_m2\nfloor,0.5,-3,\n", "row 2 (floor): temperature_K"),
    ("surface,emissivity,temperature_K,flux_W_m2\nfloor,0.5,x,\n", "row 2 (floor): temperature_K must be a number"),
    ("surface,emissivity,temperature_K,flux_W_m2\nfloor,0.5,300,\nfloor,0.5,300,\n", "row 3 (floor): the surface is given twice"),
])
def test_bad_spec_rows_are_named(text, says):
    with pytest.raises(RadiosityError, match=r"\S") as e:
        parse_spec(text, "s.csv")
    assert says in str(e.value) and "\n" not in str(e.value)


@pytest.mark.cli
def test_cli_writes_fluxes_and_refuses_a_missing_surface_before_meshing(tmp_path):
    obj = tmp_path / "box.obj"
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    faces = {"floor": (1, 4, 3, 2)[::-1], "ceiling": (5, 6, 7, 8)[::-1],
             "walls": [(1, 5, 8, 4)[::-1], (2, 3, 7, 6)[::-1], (1, 2, 6, 5)[::-1],
                       (4, 8, 7, 3)[::-1]]}
    lines = [f"v {x} {y} {z}" for x, y, z in v]
    for name, fs in faces.items():
        lines.append(f"o {name}")
        for f in (fs if isinstance(fs[0], tuple) else [fs]):
            lines.append("f " + " ".join(map(str, f)))
    obj.write_text("\n".join(lines) + "\n")
    spec = tmp_path / "spec.csv"
    out = tmp_path / "fluxes.csv"
    spec.write_text("surface,emissivity,temperature_K,flux_W_m2\nfloor,0.8,600,\n")
    p = subprocess.run([sys.executable, "-m", "radiosity", "thermal", obj, "--surfaces", spec,
                        "-o", out], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert "ceiling" in p.stderr and not out.exists()
    spec.write_text("surface,emissivity,temperature_K,flux_W_m2\nfloor,0.8,600,\n"
                    "ceiling,0.5,300,\nwalls,0.4,,0\n")
    p = subprocess.run([sys.executable, "-m", "radiosity", "thermal", obj, "--surfaces", spec,
                        "-o", out, "--method", "exact", "--max-edge", "0.5"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    rows = [ln.split(",") for ln in out.read_text().splitlines()]
    assert rows[0] == ["surface", "area", "emissivity", "temperature_K", "flux_W_m2", "heat_W"]
    heat = {r[0]: float(r[5]) for r in rows[1:]}
    assert heat["floor"] > 0 > heat["ceiling"]
    assert abs(sum(heat.values())) < 1e-6 * heat["floor"]
    assert "balance" in p.stdout


def test_thermal_takes_exactly_the_methods_that_give_a_matrix():
    from radiosity.formfactors import MATRIX_METHODS
    from radiosity.studies.thermal import THERMAL_METHODS

    assert sorted(THERMAL_METHODS) == sorted(MATRIX_METHODS)
