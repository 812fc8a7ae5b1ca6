"""The pinhole camera a scene may carry: position, look-at, up, vertical field of view, image size."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SceneError

__all__ = ["Camera"]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: right-handed look-at, scene up is image up.

    Parameters
    ----------
    position, look_at : (3,) float
        Eye and target points, scene units; they must differ.
    up : (3,) float
        The direction that appears upward in the image; not parallel to
        ``look_at - position`` (nor zero).
    fov : float
        Vertical field of view, degrees, in (0, 180).
    width, height : int
        Image size in pixels, >= 1.

    Raises
    ------
    SceneError
        One line naming the bad parameter.
    """

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov: float = 40.0
    width: int = 256
    height: int = 256

    def __post_init__(self):
        for name in ("position", "look_at", "up"):
            try:
                v = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                v = np.zeros(0)
            if v.size != 3 or not np.all(np.isfinite(v)):
                raise SceneError(f"camera {name} must be three finite numbers")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        if isinstance(self.fov, (str, bytes, bool, np.bool_)) or \
                not isinstance(self.fov, (int, float, np.integer, np.floating)):
            raise SceneError(f"camera field of view must be a number of degrees, "
                             f"got {type(self.fov).__name__}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise SceneError(f"image {name} must be a whole number of pixels, "
                                 f"got {value!r}")
        if not (0 < self.fov < 180):
            raise SceneError(f"camera field of view {self.fov} must lie in (0, 180) degrees")
        if self.width < 1 or self.height < 1:
            raise SceneError("image width and height must be positive")
        fwd = np.subtract(self.look_at, self.position)
        if np.linalg.norm(fwd) == 0:
            raise SceneError("camera position and look-at point coincide")
        if np.linalg.norm(np.cross(fwd, self.up)) <= 1e-12 * np.linalg.norm(fwd) * np.linalg.norm(self.up):
            raise SceneError("camera up vector is parallel to the view direction")

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward) unit vectors in world space."""
        f = np.subtract(self.look_at, self.position).astype(np.float64)
        f /= np.linalg.norm(f)
        r = np.cross(f, self.up)
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        return r, u, f
