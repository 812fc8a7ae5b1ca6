"""Scene types: the camera refuses what it cannot project."""

import pytest

from radiosity.errors import SceneError
from radiosity.scene import Camera


@pytest.mark.parametrize("up", [(0, 0, 0), (0, 0, 2)])
def test_camera_refuses_an_up_vector_it_cannot_use(up):
    with pytest.raises(SceneError, match="up vector"):
        Camera((0, 0, 0), (0, 0, 1), up, 40, 8, 8)


def test_camera_takes_a_tilted_up_vector():
    Camera((0, 0, 0), (0, 0, 1), (0, 1, 1), 40, 8, 8)


@pytest.mark.parametrize("scale", [1e100, 1e-100, 1e40, 1e-35])
def test_a_scene_out_of_scale_is_refused_saying_what_range_works(cornell_scene, scale):
    from radiosity.scene import Scene, Surface

    surfaces = [Surface(s.name, s.material, s.vertices * scale, s.face_vertices, s.face_offsets)
                for s in cornell_scene.surfaces]
    with pytest.raises(SceneError, match=r"scale is out of range.*1e-30 to 1e\+30"):
        Scene(surfaces, cornell_scene.materials)


def test_a_scene_at_the_edges_of_the_range_is_taken(cornell_scene):
    from radiosity.scene import Scene, Surface

    for scale in (1e-25, 1e25):
        surfaces = [Surface(s.name, s.material, s.vertices * scale, s.face_vertices,
                            s.face_offsets) for s in cornell_scene.surfaces]
        assert Scene(surfaces, cornell_scene.materials).total_area > 0
