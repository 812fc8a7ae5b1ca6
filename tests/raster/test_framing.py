"""A scene without a camera is framed from its geometry (radiosity.raster.camera.frame_scene)."""

import numpy as np
import pytest

from radiosity.io.obj import parse_obj
from radiosity.meshing import mesh_scene
from radiosity.pipeline.runner import back_face_fraction, camera_for, framed_camera

pytest.importorskip("embreex")

# a 4 x 2.5 x 3 box; each face counter-clockwise seen from outside
_CORNERS = [(0, 0, 0), (4, 0, 0), (4, 2.5, 0), (0, 2.5, 0),
            (0, 0, 3), (4, 0, 3), (4, 2.5, 3), (0, 2.5, 3)]
_FACES = {"floor": [1, 2, 6, 5], "ceiling": [4, 8, 7, 3], "front": [1, 4, 3, 2],
          "back": [5, 6, 7, 8], "left": [1, 5, 8, 4], "right": [2, 3, 7, 6]}


def box_obj(inward: bool, faces=_FACES) -> str:
    """A closed box as OBJ text; ``inward``: the faces face into it (a room)."""
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in _CORNERS)
    for name, f in faces.items():
        text += f"g {name}\nf {' '.join(map(str, f[::-1] if inward else f))}\n"
    return text


def _scene(text):
    with pytest.warns(UserWarning):          # no usemtl: the default grey material
        return parse_obj(text)


def _inside(p, lo=(0, 0, 0), hi=(4, 2.5, 3)):
    return all(a < x < b for a, x, b in zip(lo, p, hi))


def test_a_room_without_a_camera_is_seen_from_inside_and_shows_front_faces():
    sc = _scene(box_obj(inward=True))
    cam, how = framed_camera(sc)
    assert how == "inside" and _inside(cam.position)
    # eye height: above the middle of the room, which has a floor (+y up)
    assert cam.position[1] > 1.25
    mesh = mesh_scene(sc, patches=100)
    assert back_face_fraction(sc, mesh, cam) < 0.05
    assert camera_for(sc) == cam


def test_a_closed_object_facing_out_is_seen_from_outside_and_shows_front_faces():
    sc = _scene(box_obj(inward=False))
    cam, how = framed_camera(sc)
    assert how == "outside" and not _inside(cam.position)
    assert back_face_fraction(sc, mesh_scene(sc, patches=100), cam) < 0.05


def test_an_open_sheet_is_seen_from_the_side_it_faces():
    # one quad facing +z: the old -z default saw only its back
    sc = _scene("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    cam, how = framed_camera(sc)
    assert how == "outside" and cam.position[2] > 0
    assert back_face_fraction(sc, mesh_scene(sc, patches=16), cam) == 0.0


def test_a_scene_with_its_own_camera_keeps_it():
    from radiosity.io import load_scene

    sc = load_scene("cornell-box")
    assert camera_for(sc) is sc.camera


def test_a_room_with_one_wall_facing_out_is_still_seen_from_inside():
    # the front wall reversed: most of the sphere around the centre still meets fronts
    faces = dict(_FACES)
    faces["front"] = faces["front"][::-1]
    cam, how = framed_camera(_scene(box_obj(inward=True, faces=faces)))
    assert how == "inside" and _inside(cam.position)
    assert np.isfinite(cam.position).all()


def test_a_box_open_on_one_side_is_seen_from_outside_through_the_opening():
    from pathlib import Path

    from radiosity.io import load_scene

    sc = load_scene(Path(__file__).parents[1] / "data" / "cornell_box.obj")   # open toward -z
    assert sc.camera is None
    cam, how = framed_camera(sc)
    assert how == "outside" and cam.position[2] < sc.bounds[0][2]
    assert back_face_fraction(sc, mesh_scene(sc, patches=100), cam) < 0.05


@pytest.mark.parametrize("rooms", [8, 40])
def test_in_a_floor_of_rooms_the_camera_looks_across_a_room_not_into_a_partition(rooms):
    from radiosity.raster.camera import _scene_triangles, _view_depth, frame_scene
    from radiosity.rays import RayScene
    from radiosity.io import load_scene
    scene = load_scene(f"office:{rooms}")
    scene.camera = None
    cam, how = frame_scene(scene)
    rays = RayScene(*_scene_triangles(scene))
    assert how == "inside"
    # the office's rooms are about 4 m across and 3 m high: the view's median reach is
    # more than a room's height (a partition beside the camera is under a metre away)
    assert _view_depth(rays, cam) > 3.0


def _cuboid(lo, hi, inward=False):
    """The six faces of an axis-aligned box, counter-clockwise seen from outside (or in)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    c = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=float)
    out = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return [c[q[::-1] if inward else q] for q in out]


def _glowing_cubes_and_a_speck():
    """Khronos' EmissiveStrengthTest in kind: a row of five glowing unit cubes, each twice
    as bright as the last, and a tiny grey triangle 50 units away that makes the
    bounding box large and empty."""
    from radiosity.scene import Material, Scene, Surface

    surfaces = [Surface.from_polygons(f"cube{k}", f"glow{k}", _cuboid((2 * k, 0, 0), (2 * k + 1, 1, 1)))
                for k in range(5)]
    surfaces.append(Surface.from_polygons("speck", "grey",
                                          [[(40, 30, -40), (40.2, 30, -40), (40.2, 30.2, -40)]]))
    materials = {f"glow{k}": Material(f"glow{k}", diffuse=0.0,
                                      emission=(0.1 * 2 ** k, 0.5 * 2 ** k, 0.9 * 2 ** k))
                 for k in range(5)}
    materials["grey"] = Material("grey", diffuse=0.5)
    return Scene(surfaces, materials)


def test_a_small_lit_object_in_a_large_empty_box_is_framed_centred_and_fills_the_frame():
    from radiosity.pipeline.options import Settings
    from radiosity.pipeline.runner import run

    scene = _glowing_cubes_and_a_speck()
    cam, how = framed_camera(scene, 64, 64)
    image = run(scene, Settings(patches=60, resolution=16, spp=4, camera=cam)).image
    y = image @ np.array([0.2126, 0.7152, 0.0722])
    w = y / (y + np.median(y[y > 0]))                    # as a tone curve weighs it
    rows, cols = np.mgrid[0:64, 0:64] + 0.5
    centre = np.array([(w * cols).sum(), (w * rows).sum()]) / w.sum() / 64
    assert np.all(np.abs(centre - 0.5) < 0.06), centre   # bounding-box framing: 0.17 off
    lit = w > 0.05
    span = max(np.ptp(np.flatnonzero(lit.any(axis=0))), np.ptp(np.flatnonzero(lit.any(axis=1))))
    assert span + 1 >= 0.6 * 64                          # bounding-box framing: 11%


def _room_with_a_block(lo, hi):
    """A closed 4 x 2.5 x 3 room (faces inward), a lamp under the ceiling, a block on the floor."""
    from radiosity.scene import Material, Scene, Surface

    lamp = [(1.5, 2.49, 1.0), (2.5, 2.49, 1.0), (2.5, 2.49, 2.0), (1.5, 2.49, 2.0)]
    return Scene([Surface.from_polygons("walls", "white", _cuboid((0, 0, 0), (4, 2.5, 3), True)),
                  Surface.from_polygons("lamp", "lamp", [lamp]),
                  Surface.from_polygons("block", "white", _cuboid(lo, hi))],
                 {"white": Material("white", diffuse=0.7),
                  "lamp": Material("lamp", diffuse=0.0, emission=5.0)})


@pytest.mark.parametrize("block, least", [(((1.2, 0, 1.0), (2.0, 1.2, 1.8)), 0.35),
                                          (((1.2, 0, 0.8), (2.8, 1.8, 2.2)), 0.25)])
def test_inside_a_closed_room_with_a_block_the_camera_sees_much_of_the_room(block, least):
    # from 12% in from a corner towards the centre, 60 degrees: 26% (the big block 10%)
    from radiosity.raster.camera import _scene_triangles, project
    from radiosity.rays import RayScene

    scene = _room_with_a_block(*block)
    cam, how = framed_camera(scene, 64, 64)
    assert how == "inside"
    # a 24 x 24 grid of points on each wall, floor and ceiling: those the camera sees
    walls = _cuboid((0, 0, 0), (4, 2.5, 3), True)
    g = (np.arange(24) + 0.5) / 24
    u, v = (a.ravel()[:, None] for a in np.meshgrid(g, g))
    points = np.concatenate([q[0] + u * (q[1] - q[0]) + v * (q[3] - q[0]) for q in walls])
    normals = np.concatenate([np.repeat(np.cross(q[1] - q[0], q[3] - q[0])[None], len(u), 0)
                              for q in walls])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    pix, depth = project(cam, points)
    eye = np.asarray(cam.position)
    framed = ((depth > 0) & np.all((pix >= 0) & (pix <= 64), axis=1)
              & (np.einsum("ij,ij->i", eye - points, normals) > 0))
    rays = RayScene(*_scene_triangles(scene))
    k = np.flatnonzero(framed)
    seen = rays.visible(points[k], np.broadcast_to(eye, (len(k), 3)), normals[k], None)
    assert seen.sum() / len(points) >= least
