"""Form factors through thin panes: light from a patch reaches what lies behind a pane
times the pane's transmission, the pane keeping its own full solid angle."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity.formfactors import form_factors
from radiosity.formfactors.closed_forms import parallel_rectangles
from radiosity.formfactors.direct_light import patch_transmission
from radiosity.meshing import mesh_scene
from radiosity.scene import BACK_SUFFIX, Camera, Material, Scene, Surface, expand_two_sided

T = 0.7
#: Each method's usual accuracy on two unit plates at unit distance, 4 x 4 patches each
#: (the hemicube and the ray cast sample from patch centres; exact is quadrature).
ACCURACY = {"hemicube": 0.02, "raycast": 0.02, "exact": 1e-4}
RESOLUTION = 32


def _square(z, half, up):
    c = [(-half, -half, z), (half, -half, z), (half, half, z), (-half, half, z)]
    return c if up else c[::-1]


def _plates(t, two_sided=False, pane=True):
    """Unit plates a (z = 0, facing up) and b (z = 1, facing down), and a 3 x 3 pane at
    z = 0.5 of transmission t between them; meshed at 0.25."""
    surfs = [Surface.from_polygons("a", "m", [_square(0.0, 0.5, True)]),
             Surface.from_polygons("b", "m", [_square(1.0, 0.5, False)])]
    if pane:
        surfs.append(Surface.from_polygons("pane", "g", [_square(0.5, 1.5, False)],
                                           two_sided=two_sided))
    sc = Scene(surfs, {"m": Material("m", diffuse=0.5),
                       "g": Material("g", diffuse=0.05, transmission=t)},
               Camera((0, -3, 0.5), (0, 0, 0.6), fov=60, width=8, height=8, up=(0, 0, 1)))
    sc = expand_two_sided(sc) if two_sided else sc
    m = mesh_scene(sc, max_edge=0.25)
    return sc, m


def _ff(m, method, transmission=None):
    return form_factors(m, method, resolution=RESOLUTION,
                        transmission=transmission).toarray().astype(np.float64)


def _between(m, F, i, j):
    a = m.patch_surface == m.surface_names.index(i)
    b = m.patch_surface == m.surface_names.index(j)
    area = m.patch_area[a]
    return (area[:, None] * F[np.ix_(a, b)]).sum() / area.sum()


@pytest.mark.parametrize("two_sided", [False, True])
@pytest.mark.parametrize("method", ["hemicube", "raycast", "exact"])
def test_plates_behind_a_pane_see_t_times_the_closed_form(method, two_sided):
    sc, m = _plates(T, two_sided)
    F = _ff(m, method, patch_transmission(sc, m))
    closed = parallel_rectangles(1.0, 1.0, 1.0)
    assert _between(m, F, "a", "b") == pytest.approx(T * closed, rel=ACCURACY[method])
    assert _between(m, F, "b", "a") == pytest.approx(T * closed, rel=ACCURACY[method])
    # and exactly T times what the same method sees with no pane (same pixels, same rays)
    _, bare = _plates(T, pane=False)
    Fb = _ff(bare, method)
    assert _between(m, F, "a", "b") == pytest.approx(T * _between(bare, Fb, "a", "b"), rel=1e-5)


@pytest.mark.parametrize("method", ["hemicube", "raycast", "exact"])
def test_a_pane_of_t_zero_gives_the_opaque_occluders_form_factors_exactly(method):
    sc, m = _plates(0.0)
    assert patch_transmission(sc, m) is None
    F0 = _ff(m, method)
    assert np.array_equal(_ff(m, method, np.zeros(m.n_patches)), F0)
    assert np.array_equal(_ff(m, method, np.zeros((m.n_patches, 3))), F0)
    assert _between(m, F0, "a", "b") == 0.0


@pytest.mark.parametrize("method", ["hemicube", "raycast", "exact"])
def test_a_pane_keeps_its_full_solid_angle_and_rows_gain_t_times_the_through_part(method):
    sc0, m0 = _plates(0.0)
    sc, m = _plates(T)
    F0 = _ff(m0, method)
    F = _ff(m, method, patch_transmission(sc, m))
    pane = m.patch_surface == m.surface_names.index("pane")
    np.testing.assert_allclose(F[:, pane], F0[:, pane], rtol=1e-6, atol=1e-9)
    # rows gain T times what lies behind the pane: plate b, as a sees it with no pane
    _, bare = _plates(T, pane=False)
    Fb = _ff(bare, method)
    a = m.patch_surface == m.surface_names.index("a")
    on = {n: bare.patch_surface == bare.surface_names.index(n) for n in "ab"}
    ab = Fb[np.ix_(on["a"], on["b"])].sum(axis=1)
    np.testing.assert_allclose(F[a].sum(axis=1), F0[a].sum(axis=1) + T * ab, rtol=1e-5)


def test_the_through_part_is_reciprocal_patch_by_patch_by_the_exact_method():
    sc, m = _plates(T)
    F = _ff(m, "exact", patch_transmission(sc, m))
    a = np.flatnonzero(m.patch_surface == m.surface_names.index("a"))
    b = np.flatnonzero(m.patch_surface == m.surface_names.index("b"))
    ab = m.patch_area[a, None] * F[np.ix_(a, b)]
    ba = m.patch_area[b, None] * F[np.ix_(b, a)]
    np.testing.assert_allclose(ab, ba.T, rtol=1e-5)


@pytest.mark.parametrize("method", ["hemicube", "raycast"])
def test_the_through_part_is_reciprocal_plate_to_plate(method):
    # patch by patch these sample from centroids (not reciprocal); over the plates, to 1%
    sc, m = _plates(T)
    F = _ff(m, method, patch_transmission(sc, m))
    assert _between(m, F, "a", "b") == pytest.approx(_between(m, F, "b", "a"), rel=0.01)


# --------------------------------------------------------------------------- a lamp under glass

def _covered_lamp(closed_box, t):
    """The closed unit box (reflectance 0.5) with a lamp on its ceiling and a two-sided
    glass cover of transmission t wall to wall under it: the lamp shines only through."""
    lamp = Surface.from_polygons("lamp", "lamp", [[(0.3, 0.95, 0.3), (0.7, 0.95, 0.3),
                                                   (0.7, 0.95, 0.7), (0.3, 0.95, 0.7)]])
    cover = Surface.from_polygons("cover", "glass", [[(0, 0.8, 0), (1, 0.8, 0), (1, 0.8, 1),
                                                      (0, 0.8, 1)]], two_sided=True)
    return closed_box(0.5, None, extra=[lamp, cover], materials={
        "lamp": Material("lamp", diffuse=0.0, emission=1.0),
        "glass": Material("glass", diffuse=0.1, transmission=t)})


def _balance(r, t):
    """Absorbed over emitted power (RGB) and the floor's mean radiosity of a solution."""
    m = r.mesh
    B, E, rho = r.patch_radiosity, m.patch_emitted_radiosity, m.patch_reflectance
    G = r.form_factors @ B                       # what each patch takes in, W / m^2
    # both sides of a two-sided pane absorb 1 - rho - T (the back copy's T = 1 for light
    # only says the pair attenuates once)
    trans = np.zeros_like(rho)
    names = [k for k, n in enumerate(m.surface_names) if n in ("cover", "cover" + BACK_SUFFIX)]
    trans[np.isin(m.patch_surface, names)] = t
    absorbed = (m.patch_area[:, None] * (1 - rho - trans) * G).sum(axis=0)
    emitted = (m.patch_area[:, None] * E).sum(axis=0)
    floor = m.patch_surface == m.surface_names.index("floor")
    return absorbed / emitted, float(np.average(B[floor, 0], weights=m.patch_area[floor]))


@pytest.mark.parametrize("method", ["hemicube", pytest.param("raycast", marks=pytest.mark.slow)])
def test_a_lamp_under_a_glass_cover_lights_the_room_and_energy_balances(method, closed_box):
    from radiosity.pipeline.runner import Settings, solve_scene

    settings = Settings(patches=300, method=method, tol=1e-10, resolution=128)
    shut, dark_floor = _balance(solve_scene(_covered_lamp(closed_box, 0.0), settings), 0.0)
    through, lit_floor = _balance(solve_scene(_covered_lamp(closed_box, 0.8), settings), 0.8)
    # absorbed = emitted to the method's accuracy: its rows are not reciprocal near the
    # lamp, and more so when the light is shut in the slot above an opaque cover
    np.testing.assert_allclose(through, 1.0, rtol=0.02)
    np.testing.assert_allclose(shut, 1.0, rtol=0.05)
    # shut in by an opaque cover, the floor gets only what slips past its edges
    assert dark_floor < 0.02 * lit_floor


def test_a_tinted_cover_passes_each_channel_as_a_grey_cover_of_that_channels_t(closed_box):
    # the channels do not couple: channel c of a tinted pane is a grey pane of T_c
    from radiosity.pipeline.runner import Settings, solve_scene

    settings = Settings(patches=200, method="hemicube", tol=1e-10, resolution=64)

    def floor(t):
        r = solve_scene(_covered_lamp(closed_box, t), settings)
        m = r.mesh
        f = m.patch_surface == m.surface_names.index("floor")
        return np.average(r.patch_radiosity[f], axis=0, weights=m.patch_area[f])

    tint = (0.8, 0.6, 0.4)
    tinted = floor(tint)
    grey = [floor((t,) * 3)[c] for c, t in enumerate(tint)]
    np.testing.assert_allclose(tinted, grey, rtol=1e-6)
    assert tinted[0] > tinted[1] > tinted[2]
