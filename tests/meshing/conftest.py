"""Polygons that stress triangulation: a comb (half its corners reflex) and a star."""

import numpy as np
import pytest


def comb(teeth):
    """A comb, counter-clockwise: a base strip with ``teeth`` long thin teeth (1 wide, 9 long)."""
    pts = [(2 * teeth - 1, 0.0), (0.0, 0.0)]
    for k in range(teeth):
        x = 2.0 * k
        pts += [(x, 1.0), (x, 10.0), (x + 1, 10.0), (x + 1, 1.0)]
    return np.array(pts)[::-1]


def star(n, r_in=0.3):
    """A star of n corners, counter-clockwise, alternating radius 1 and ``r_in``."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = np.where(np.arange(n) % 2 == 0, 1.0, r_in)
    return np.c_[r * np.cos(t), r * np.sin(t)]


@pytest.fixture
def shapes():
    """The generators, by name: ``shapes["comb"](teeth)``, ``shapes["star"](n)``."""
    return {"comb": comb, "star": star}
