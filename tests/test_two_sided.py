"""Two-sided surfaces: each side its own patches and radiosity, each side occluding."""

import dataclasses
import warnings

import numpy as np
import pytest

from radiosity.errors import SceneError
from radiosity.formfactors import form_factors
from radiosity.formfactors.closed_forms import parallel_rectangles
from radiosity.meshing import mesh_scene
from radiosity.pipeline.options import OptionsError, Settings
from radiosity.pipeline.runner import render_radiance, render_result, solve_scene
from radiosity.scene import (BACK_SUFFIX, Camera, Material, Scene, Surface, expand_two_sided,
                             two_sided_offset)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

H, RHO, LA, LB = 0.5, 0.6, 2.0, 0.5


def _square(z, up=True, lo=0.0, hi=1.0):
    p = [(lo, lo, z), (hi, lo, z), (hi, hi, z), (lo, hi, z)]
    return p if up else p[::-1]


def _plate_between_lamps(two_sided=True, up=True, lamp_b=LB):
    """A unit plate at z=0 between a lamp above (radiance LA) and one below (lamp_b)."""
    surfaces = [Surface.from_polygons("plate", "grey", [_square(0.0, up)], two_sided=two_sided),
                Surface.from_polygons("top", "lamp_a", [_square(H, False)])]
    if lamp_b is not None:
        surfaces.append(Surface.from_polygons("bottom", "lamp_b", [_square(-H, True)]))
    return Scene(surfaces, {"grey": Material("grey", diffuse=RHO),
                            "lamp_a": Material("lamp_a", diffuse=0.0, emission=LA),
                            "lamp_b": Material("lamp_b", diffuse=0.0, emission=lamp_b or 0.0)})


FAST = {"hemicube": dict(patches=64, resolution=64), "raycast": dict(patches=64, resolution=32),
        "exact": dict(patches=64), "hierarchical": dict(epsilon=1e-4)}
TOL = {"hemicube": 0.02, "raycast": 0.03, "exact": 2e-3, "hierarchical": 0.02}


@pytest.mark.parametrize("method", list(FAST))
def test_each_side_of_a_plate_between_two_lamps_gets_the_closed_form(method):
    # black lamps reflect nothing: each side's radiance is rho L F(plate -> its lamp)
    r = solve_scene(_plate_between_lamps(), Settings(method=method, **FAST[method]))
    L = r.surface_radiance()
    F = parallel_rectangles(1.0, 1.0, H)
    assert L["plate"] == pytest.approx(np.full(3, RHO * LA * F), rel=TOL[method])
    assert L["plate" + BACK_SUFFIX] == pytest.approx(np.full(3, RHO * LB * F), rel=TOL[method])


def test_each_side_is_what_the_one_sided_plate_facing_that_lamp_gets():
    s = Settings(method="exact", patches=64)
    two = solve_scene(_plate_between_lamps(), s).surface_radiance()
    up = solve_scene(_plate_between_lamps(two_sided=False), s).surface_radiance()
    down = solve_scene(_plate_between_lamps(two_sided=False, up=False), s).surface_radiance()
    assert two["plate"] == pytest.approx(up["plate"], rel=1e-3)
    assert two["plate" + BACK_SUFFIX] == pytest.approx(down["plate"], rel=1e-3)


@pytest.mark.parametrize("method", ["hemicube", "exact", "hierarchical"])
def test_equal_lamps_light_both_sides_equally(method):
    r = solve_scene(_plate_between_lamps(lamp_b=LA), Settings(method=method, **FAST[method]))
    L = r.surface_radiance()
    assert L["plate" + BACK_SUFFIX] == pytest.approx(L["plate"], rel=TOL[method])


@pytest.mark.parametrize("method", ["hemicube", "exact", "hierarchical"])
def test_the_back_of_an_open_plate_is_black_only_where_nothing_lights_it(method):
    alone = _plate_between_lamps(lamp_b=None)
    L = solve_scene(alone, Settings(method=method, **FAST[method])).surface_radiance()
    assert np.all(L["plate"] > 0) and np.all(L["plate" + BACK_SUFFIX] == 0)
    # a grey floor under it, lit around the plate, lights the back
    floor = Surface.from_polygons("floor", "grey", [_square(-H, True, -2.0, 3.0)])
    lit = Scene([*alone.surfaces, floor], alone.materials)
    L = solve_scene(lit, Settings(method=method, **FAST[method])).surface_radiance()
    assert np.all(L["plate" + BACK_SUFFIX] > 0.01 * L["plate"])


def _box_with_plate():
    """A closed unit cube, faces inward, a lamp on top, a two-sided plate in the middle."""
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    inward = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [1, 5, 6, 2], [2, 6, 7, 3], [3, 7, 4, 0]]
    walls = Surface.from_polygons("walls", "white", [c[q] for q in inward[:5]])
    lamp = Surface.from_polygons("lamp", "lamp", [c[inward[5]]])
    plate = Surface.from_polygons("plate", "grey", [[(0.31, 0.23, 0.537), (0.71, 0.23, 0.537),
                                                     (0.71, 0.83, 0.537), (0.31, 0.83, 0.537)]],
                                  two_sided=True)
    return Scene([walls, lamp, plate],
                 {"white": Material("white", diffuse=0.7), "grey": Material("grey", diffuse=0.5),
                  "lamp": Material("lamp", diffuse=0.3, emission=1.0)})


@pytest.mark.parametrize("method", ["hemicube", "exact"])
def test_form_factor_rows_sum_to_one_in_a_closed_box_with_a_two_sided_plate(method):
    # exact: the walls' rows carry the noise of 16 visibility rays past the plate
    tol = 0.01 if method == "exact" else 1e-3
    scene = _box_with_plate()
    mesh = mesh_scene(expand_two_sided(scene), patches=150)
    rows = np.asarray(form_factors(mesh, method, resolution=128).sum(axis=1)).ravel()
    assert rows.max() <= 1 + tol
    assert rows == pytest.approx(np.ones(mesh.n_patches), abs=tol)
    # one-sided, the plate's black back takes what reaches it out of the rows
    one = mesh_scene(expand_two_sided(scene, False), patches=150)
    rows = np.asarray(form_factors(one, method, resolution=128).sum(axis=1)).ravel()
    assert rows.min() < 0.9


def test_a_closed_box_with_a_two_sided_plate_absorbs_the_power_it_emits():
    r = solve_scene(_box_with_plate(), Settings(method="exact", patches=150, tol=1e-10))
    m = r.mesh
    B, E, rho, A = r.patch_radiosity, m.patch_emitted_radiosity, m.patch_reflectance, m.patch_area
    absorbed = (A[:, None] * (1 - rho) * (B - E) / rho).sum(axis=0)   # (1 - rho) H A
    emitted = (A[:, None] * E).sum(axis=0)
    assert absorbed == pytest.approx(emitted, rel=0.01)


def test_a_one_sided_scene_is_not_copied_and_solves_bit_identically(cornell_scene):
    assert expand_two_sided(cornell_scene) is cornell_scene
    assert expand_two_sided(cornell_scene, False) is cornell_scene
    s = dict(patches=60, resolution=32)
    a = solve_scene(cornell_scene, Settings(**s))
    b = solve_scene(cornell_scene, Settings(two_sided=False, **s))
    assert a.scene is cornell_scene and b.scene is cornell_scene
    assert a.mesh.surface_names == [s.name for s in cornell_scene.surfaces]
    assert np.array_equal(a.patch_radiosity, b.patch_radiosity)


def test_the_back_copy_faces_the_other_way_just_behind_its_front():
    # a cube as one surface: shared vertices at sharp creases and corners
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    out = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    cube = Surface("cube", "m", c, np.array(out).ravel(), np.arange(0, 25, 4), two_sided=True)
    scene = Scene([cube], {"m": Material("m")})
    front, back = expand_two_sided(scene).surfaces
    assert back.name == "cube" + BACK_SUFFIX and back.back_of == "cube" and front.two_sided
    assert np.allclose(back.area_vectors, -front.area_vectors, atol=1e-9)
    delta = two_sided_offset(scene)
    n = front.area_vectors / front.face_areas[:, None]
    for k in range(front.n_faces):
        # every back corner lies behind its face's plane, by half to all of the offset
        depth = (front.face(k) @ n[k]).mean() - back.face(k) @ n[k]
        assert np.all((depth >= 0.5 * delta * (1 - 1e-6)) & (depth <= delta * (1 + 1e-6)))


def test_names_stay_unique_and_a_second_expansion_adds_nothing():
    scene = _plate_between_lamps(two_sided=False)
    taken = Surface.from_polygons("plate (back)", "grey", [_square(2.0)])
    scene = Scene([*scene.surfaces, taken], scene.materials)
    once = expand_two_sided(scene, ["grey"])
    names = [s.name for s in once.surfaces]
    assert len(set(names)) == len(names) == 6       # plate and the taken name, each backed
    assert "plate (back 2)" in names
    twice = expand_two_sided(once, True)            # only the lamps are new
    assert len(twice.surfaces) == 8
    assert [s for s in twice.surfaces if s.material == "grey"] == \
        [s for s in once.surfaces if s.material == "grey"]


def test_an_unknown_material_name_is_refused_with_the_scenes_materials():
    with pytest.raises(SceneError, match="'nope'.*its materials: grey, lamp_a, lamp_b"):
        expand_two_sided(_plate_between_lamps(), ["nope"])
    with pytest.raises(OptionsError, match="'nope'"):
        solve_scene(_plate_between_lamps(), Settings(two_sided="nope", patches=10))


def test_the_image_shows_each_side_its_own_radiance():
    scene = _plate_between_lamps()
    r = solve_scene(scene, Settings(method="exact", patches=16))
    L = r.surface_radiance()
    settings = Settings(interpolation="flat", spp=1)
    for z, name in ((0.25, "plate"), (-0.25, "plate" + BACK_SUFFIX)):
        cam = Camera((0.5, 0.5, z), (0.5, 0.5, 0.0), (0, 1, 0), 20.0, 9, 9)
        image = render_radiance(r.scene, r.mesh, r.patch_radiance,
                                settings.replace(camera=cam), r.element_radiance)
        # flat shading: the centre pixel shows the element's value, near the mean
        assert image[4, 4] == pytest.approx(L[name], rel=0.1)


def test_two_sided_option_values():
    assert Settings(two_sided="all").mesh.two_sided is True
    assert Settings(two_sided=" None ").mesh.two_sided is False
    assert Settings(two_sided="a, b,a").mesh.two_sided == ("a", "b")
    assert Settings(two_sided=["x"]).mesh.two_sided == ("x",)
    assert Settings().mesh.two_sided is None
    for bad in ("", "a,,b", 3, ["a", 1], []):
        with pytest.raises(OptionsError, match="two_sided"):
            Settings(two_sided=bad)


def test_material_reflectance_of_one_or_more_is_capped_with_one_warning():
    from radiosity.scene import MAX_REFLECTANCE

    for value, expect in ((1.0, [MAX_REFLECTANCE] * 3), ((1.5, 0.97, 0.2), [MAX_REFLECTANCE,
                                                                          MAX_REFLECTANCE, 0.2])):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            m = Material("w", diffuse=value)
        assert m.diffuse.tolist() == expect and len(caught) == 1
        assert "capped" in str(caught[0].message)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(SceneError):
            Material("w", diffuse=bad)


def test_a_closed_white_room_of_capped_reflectance_converges():
    scene = _box_with_plate()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        white = Material("white", diffuse=1.0)
        scene = Scene(scene.surfaces, {**scene.materials, "white": white,
                                       "grey": Material("grey", diffuse=1.0)})
    r = solve_scene(scene, Settings(method="exact", patches=60, tol=1e-8))
    assert r.solution.converged
    m = r.mesh
    B, E, rho, A = r.patch_radiosity, m.patch_emitted_radiosity, m.patch_reflectance, m.patch_area
    absorbed = (A[:, None] * (1 - rho) * (B - E) / rho).sum(axis=0)
    assert absorbed == pytest.approx((A[:, None] * E).sum(axis=0), rel=0.02)


def test_expansion_keeps_the_scenes_lights_and_exposure():
    from radiosity.io import load_scene
    from radiosity.lights import PointLight
    scene = load_scene("cornell-box")
    scene.lights = (PointLight(position=(278.0, 400.0, 279.0), intensity=(1.0, 1.0, 1.0)),)
    for s in scene.surfaces:
        s.two_sided = True
    out = expand_two_sided(scene)
    assert len(out.surfaces) == 2 * len(scene.surfaces)
    assert out.lights == scene.lights and out.exposure == scene.exposure == 0.0


def _wound_away_two_sided(scene):
    """``scene`` with every face but the lamp's wound away from the room and marked two-sided.

    (A two-sided lamp would light the ceiling too: the lamp stays as it is.)
    """
    flipped = []
    for s in scene.surfaces:
        if np.any(scene.materials[s.material].emission > 0):
            flipped.append(s)
            continue
        fo = s.face_offsets
        face_of = np.repeat(np.arange(s.n_faces), np.diff(fo))
        reverse = fo[face_of] + fo[face_of + 1] - 1 - np.arange(len(s.face_vertices))
        flipped.append(Surface(s.name, s.material, s.vertices, s.face_vertices[reverse],
                               fo.copy(), two_sided=True))
    return dataclasses.replace(scene, surfaces=flipped)


def test_a_two_sided_box_wound_away_from_the_room_renders_as_the_front_wound_box(cornell_scene):
    # the front copy and its back copy lie 1e-6 of the extent apart: from one side only
    # the one facing the camera may be drawn, or the two z-fight (black speckle: 17%
    # relative L1 here when both were drawn, 0.01% with one). A longest edge, not a patch
    # count, gives each side of the two-sided box the front-wound box's mesh.
    camera = dataclasses.replace(cornell_scene.camera, width=64, height=64)
    s = Settings(max_edge=80, resolution=64, camera=camera, spp=4)
    front = render_result(solve_scene(cornell_scene, s), s)
    away = render_result(solve_scene(_wound_away_two_sided(cornell_scene), s), s)
    l1 = np.abs(away - front).sum() / np.abs(front).sum()
    assert l1 < 0.005


def test_back_copies_are_found_by_name_without_the_scene():
    from radiosity.scene import back_to_back

    names = ["wall", "wall (back)", "lamp", "odd (back)", "pane", "pane (back 2)"]
    assert back_to_back(names).tolist() == [True, True, False, False, True, True]
    scene = expand_two_sided(_plate_between_lamps())
    names = [s.name for s in scene.surfaces]
    assert back_to_back(names, scene).tolist() == [n.startswith("plate") for n in names]
