"""Pinhole projection of world points to pixel coordinates.

Conventions (shared with :class:`radiosity.scene.Camera`):

- camera space: x right, y up, z forward (the view direction), in scene units;
- pixel space: x to the right, y *down*, origin at the top-left corner of the
  image; pixel (i, j) is the unit square [i, i+1) x [j, j+1) and its centre is
  (i + 0.5, j + 0.5);
- ``fov`` is the vertical field of view; pixels are square.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene import Camera

__all__ = ["Projection", "project"]


@dataclass(frozen=True)
class Projection:
    """A camera as numbers: ``pixel = (cx + f x / z, cy - f y / z)``.

    Attributes
    ----------
    origin : (3,) float64
        Eye position, scene units.
    rotation : (3, 3) float64
        Rows are the right, up and forward unit vectors: ``p_cam = R (p - origin)``.
    focal : float
        Focal length in pixels, ``(height / 2) / tan(fov / 2)``.
    cx, cy : float
        Principal point in pixels (the image centre).
    width, height : int
    """

    origin: np.ndarray
    rotation: np.ndarray
    focal: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_camera(cls, camera: Camera) -> "Projection":
        r, u, f = camera.basis()
        focal = 0.5 * camera.height / np.tan(np.radians(camera.fov) / 2.0)
        return cls(np.asarray(camera.position, dtype=np.float64), np.stack([r, u, f]),
                   float(focal), 0.5 * camera.width, 0.5 * camera.height,
                   int(camera.width), int(camera.height))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) to camera space (N, 3): x right, y up, z forward."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return (p - self.origin) @ self.rotation.T

    def camera_to_pixels(self, cam: np.ndarray) -> np.ndarray:
        """Camera-space points (N, 3), z > 0, to pixel coordinates (N, 2)."""
        z = cam[:, 2]
        return np.stack([self.cx + self.focal * cam[:, 0] / z,
                         self.cy - self.focal * cam[:, 1] / z], axis=1)

    def pixel_rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit world-space directions (N, 3) through pixel coordinates (N, 2)."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        d = np.stack([(px[:, 0] - self.cx) / self.focal, (self.cy - px[:, 1]) / self.focal,
                      np.ones(len(px))], axis=1) @ self.rotation
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def project(camera: Camera, points) -> tuple[np.ndarray, np.ndarray]:
    """Project world points to pixels.

    Parameters
    ----------
    camera : Camera
    points : (N, 3) array_like
        World positions, scene units.

    Returns
    -------
    pixels : (N, 2) float64
        (x, y) pixel coordinates, y down, (0, 0) the top-left image corner.
        Meaningless where ``depth <= 0`` (behind the eye).
    depth : (N,) float64
        Distance along the view direction, scene units.
    """
    proj = Projection.from_camera(camera)
    cam = proj.to_camera(points)
    with np.errstate(divide="ignore", invalid="ignore"):
        return proj.camera_to_pixels(cam), cam[:, 2]
