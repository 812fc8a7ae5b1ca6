"""What the camera sees where it sees no surface: the sky, if the scene has one.

The rasterizer leaves such pixels black (:func:`radiosity.raster.render_image`).
With a :class:`radiosity.lights.sky.Sky` the pixel's samples (the same sub-pixel
positions the rasterizer uses, :func:`sample_offsets`) are cast as rays
through the scene's cells; a ray that meets nothing shows the sky's radiance
in its direction (the ground's below the horizon), and the pixel takes the
mean over its samples. The diffuse image is 0 exactly at those samples, so
the two images add. A closed scene lets no ray out: the sky adds nothing to
its view.
"""

from __future__ import annotations

import numpy as np

from ..rays import RayScene
from ..lights.sky import Sky
from .camera import Projection
from .rasterize import sample_offsets

__all__ = ["sky_background"]

# camera rays per batch: bounds the temporary arrays
_BATCH = 1 << 20


def sky_background(camera, vertices, cells, sky: Sky, *, spp: int = 4) -> np.ndarray:
    """Radiance (H, W, 3) float32 of the sky seen past the cells, 0 where a cell is in the way.

    Parameters
    ----------
    camera : Camera
    vertices : (V, 3) array_like
        Scene units.
    cells : (N, 4) int array_like
        Tri/quad cells (``-1`` padding triangles), either side opaque.
    sky : Sky
    spp : int
        Samples per pixel, as the rasterizer's.
    """
    proj = Projection.from_camera(camera)
    w, h = proj.width, proj.height
    offsets = sample_offsets(spp)
    rays = RayScene(vertices, cells) if len(cells) else None
    py, px = np.mgrid[0:h, 0:w]
    pix = np.stack([px.ravel(), py.ravel()], axis=1).astype(np.float64)
    out = np.zeros((h * w, 3))
    step = max(1, _BATCH // len(offsets))
    for s in range(0, len(pix), step):
        p = pix[s:s + step]
        samples = (p[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
        d = proj.pixel_rays(samples)
        free = np.ones(len(d), dtype=bool) if rays is None else \
            ~rays.occluded(np.broadcast_to(proj.origin, d.shape), d)
        value = np.zeros((len(d), 3))
        value[free] = sky.radiance(d[free])
        out[s:s + step] = value.reshape(len(p), len(offsets), 3).mean(axis=1)
    return out.reshape(h, w, 3).astype(np.float32)
