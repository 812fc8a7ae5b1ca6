"""Closed-form view factors: the catalogue the form factor methods are checked against.

The formulas are taken from J. R. Howell's *A Catalog of Radiation Heat
Transfer Configuration Factors* (3rd ed., University of Texas at Austin; also in
Howell, Menguc & Siegel, *Thermal Radiation Heat Transfer*, 6th ed., 2016,
appendix C); the catalogue numbers (B-3, C-11, C-14, C-41) are quoted with each
function. ``docs/closed_forms.md`` restates every formula with its derivation
notes and the checks that back it.

All functions take lengths in any consistent unit (the view factor is
dimensionless) and broadcast over numpy arrays. For a differential area and any
planar polygon, :mod:`.lambert` gives the factor exactly.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "parallel_rectangles",
    "perpendicular_rectangles",
    "differential_to_rectangle_corner",
    "coaxial_disks",
]


def parallel_rectangles(a, b, c):
    """View factor between identical, parallel, directly opposed rectangles (Howell C-11).

    With ``X = a / c`` and ``Y = b / c``::

        F = 2 / (pi X Y) * { ln sqrt[ (1 + X^2)(1 + Y^2) / (1 + X^2 + Y^2) ]
                             + X sqrt(1 + Y^2) atan( X / sqrt(1 + Y^2) )
                             + Y sqrt(1 + X^2) atan( Y / sqrt(1 + X^2) )
                             - X atan X - Y atan Y }

    Parameters
    ----------
    a, b : array_like
        Side lengths of each rectangle (length units), > 0.
    c : array_like
        Distance between the two planes (same units), > 0.

    Returns
    -------
    F : ndarray or float
        F_12 = F_21 (the areas are equal), in [0, 1]. Broadcast shape of the inputs.
        Unit squares at unit distance (opposite faces of a cube): 0.19982.
    """
    a, b, c = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (a, b, c)))
    x = a / c
    y = b / c
    x2, y2 = x * x, y * y
    sx, sy = np.sqrt(1 + x2), np.sqrt(1 + y2)
    f = (0.5 * np.log((1 + x2) * (1 + y2) / (1 + x2 + y2))
         + x * sy * np.arctan(x / sy) + y * sx * np.arctan(y / sx)
         - x * np.arctan(x) - y * np.arctan(y))
    out = 2.0 / (np.pi * x * y) * f
    return out[()] if out.ndim == 0 else out


def perpendicular_rectangles(l, w, h):
    """View factor between two rectangles at 90 degrees sharing a full edge (Howell C-14).

    Rectangle 1 (the sender) is ``l x w`` and rectangle 2 is ``l x h``; they meet
    along their common edge of length ``l``, rectangle 1 extends a distance ``w``
    from that edge and rectangle 2 a distance ``h``. With ``H = h / l`` and
    ``W = w / l``::

        F_12 = 1 / (pi W) * { W atan(1/W) + H atan(1/H) - sqrt(H^2 + W^2) atan(1 / sqrt(H^2 + W^2))
               + 1/4 ln[ (1 + W^2)(1 + H^2) / (1 + W^2 + H^2)
                         * ( W^2 (1 + W^2 + H^2) / ((1 + W^2)(W^2 + H^2)) )^(W^2)
                         * ( H^2 (1 + H^2 + W^2) / ((1 + H^2)(H^2 + W^2)) )^(H^2) ] }

    The braces are symmetric in ``H`` and ``W``, so reciprocity
    ``w l F_12 = h l F_21`` holds by construction.

    Parameters
    ----------
    l : array_like
        Length of the common edge (length units), > 0.
    w : array_like
        Extent of the sending rectangle 1 away from the common edge, > 0.
    h : array_like
        Extent of the receiving rectangle 2 away from the common edge, > 0.

    Returns
    -------
    F_12 : ndarray or float
        From rectangle 1 (area ``l w``) to rectangle 2 (area ``l h``).
        Adjacent faces of a cube (l = w = h): 0.20004.
    """
    l, w, h = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (l, w, h)))
    H = h / l
    W = w / l
    H2, W2 = H * H, W * W
    s = np.sqrt(H2 + W2)
    # the logarithm of the product, summed term by term to keep large powers finite
    log_term = (np.log((1 + W2) * (1 + H2) / (1 + W2 + H2))
                + W2 * np.log(W2 * (1 + W2 + H2) / ((1 + W2) * (W2 + H2)))
                + H2 * np.log(H2 * (1 + H2 + W2) / ((1 + H2) * (H2 + W2))))
    f = W * np.arctan(1 / W) + H * np.arctan(1 / H) - s * np.arctan(1 / s) + 0.25 * log_term
    out = f / (np.pi * W)
    return out[()] if out.ndim == 0 else out


def differential_to_rectangle_corner(a, b, c):
    """From a differential area to a parallel rectangle, the element above one corner (Howell B-3).

    The element's plane is parallel to the rectangle's, at distance ``c``, and its
    normal passes through one corner of the ``a x b`` rectangle. With
    ``A = a / c`` and ``B = b / c``::

        F = 1 / (2 pi) * { A / sqrt(1 + A^2) atan( B / sqrt(1 + A^2) )
                         + B / sqrt(1 + B^2) atan( A / sqrt(1 + B^2) ) }

    By superposition of four such corner rectangles this gives the factor from
    any point above a parallel rectangle.

    Parameters
    ----------
    a, b : array_like
        Rectangle side lengths (length units), > 0.
    c : array_like
        Distance from the element to the rectangle's plane, > 0.

    Returns
    -------
    F : ndarray or float
        In [0, 1/4]; tends to 1/4 as ``a, b >> c``.
    """
    a, b, c = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (a, b, c)))
    A = a / c
    B = b / c
    sa, sb = np.sqrt(1 + A * A), np.sqrt(1 + B * B)
    out = (A / sa * np.arctan(B / sa) + B / sb * np.arctan(A / sb)) / (2 * np.pi)
    return out[()] if out.ndim == 0 else out


def coaxial_disks(r1, r2, h):
    """View factor between parallel coaxial disks (Howell C-41).

    With ``R1 = r1 / h``, ``R2 = r2 / h`` and ``X = 1 + (1 + R2^2) / R1^2``::

        F_12 = 1/2 * { X - sqrt( X^2 - 4 (R2 / R1)^2 ) }

    Parameters
    ----------
    r1 : array_like
        Radius of the sending disk 1 (length units), > 0.
    r2 : array_like
        Radius of the receiving disk 2, > 0.
    h : array_like
        Distance between the disks' planes, > 0.

    Returns
    -------
    F_12 : ndarray or float
        From disk 1 to disk 2.
    """
    r1, r2, h = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (r1, r2, h)))
    R1 = r1 / h
    R2 = r2 / h
    X = 1 + (1 + R2 * R2) / (R1 * R1)
    q = 4 * (R2 / R1) ** 2
    # X - sqrt(X^2 - q) cancels badly when q << X^2 (small receivers): use the
    # conjugate form q / (X + sqrt(X^2 - q)), algebraically identical
    out = 0.5 * q / (X + np.sqrt(np.maximum(X * X - q, 0.0)))
    return out[()] if out.ndim == 0 else out
