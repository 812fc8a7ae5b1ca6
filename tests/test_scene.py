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
