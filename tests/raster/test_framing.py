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
