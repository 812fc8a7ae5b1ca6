"""False-colour pictures of a scalar field (luminance, illuminance) with a labelled scale.

A designer reads light levels off a false-colour picture, not a tone-mapped
one: each value gets a colour of a fixed scale, the scale is drawn beside the
picture with its numbers, and iso-lines run along the scale's ticks. The
colour scale runs dark blue - blue - cyan - green - yellow - orange - red
(piecewise linear in sRGB between those seven colours), over a linear range
(work planes: ticks at round numbers) or a logarithmic one (images, whose
luminance spans decades: ticks at 1, 2, 5 x 10^k). Values outside the range
take the end colours; NaN (no value: a dropped grid point, the background)
is drawn grey. The digits are written with Pillow's default font.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["colour_scale", "nice_ticks", "false_colour", "grid_picture", "SCALES"]

SCALES = ("linear", "log")
_ANCHORS = np.array([[0.05, 0.05, 0.35], [0.1, 0.3, 0.95], [0.1, 0.85, 0.95], [0.2, 0.8, 0.2],
                     [0.98, 0.92, 0.15], [0.98, 0.55, 0.1], [0.8, 0.05, 0.05]])
_NAN_GREY = np.array([0.55, 0.55, 0.55])


def colour_scale(t) -> np.ndarray:
    """(..., 3) sRGB in [0, 1] of positions ``t`` (...,) on the scale, clipped to [0, 1]."""
    t = np.clip(np.nan_to_num(np.asarray(t, dtype=np.float64), nan=0.0), 0.0, 1.0)
    x = t * (len(_ANCHORS) - 1)
    i = np.minimum(x.astype(np.int64), len(_ANCHORS) - 2)
    f = (x - i)[..., None]
    return _ANCHORS[i] * (1 - f) + _ANCHORS[i + 1] * f


def nice_ticks(lo: float, hi: float, scale: str = "linear", n: int = 6) -> np.ndarray:
    """Round tick values within [lo, hi]: steps of 1, 2 or 5 x 10^k (linear, about ``n``
    of them), or 1, 2, 5 x 10^k themselves (log)."""
    if scale == "log":
        lo, hi = max(lo, 1e-300), max(hi, 1e-300)
        k0, k1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
        t = np.array([m * 10.0 ** k for k in range(k0, k1 + 1) for m in (1, 2, 5)])
        t = t[(t >= lo * (1 - 1e-9)) & (t <= hi * (1 + 1e-9))]
        if len(t) > 10:
            t = t[np.isclose(t / 10.0 ** np.floor(np.log10(t)), 1.0)]
        return t
    span = hi - lo
    if not span > 0:
        return np.array([lo])
    raw = span / max(n, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    return np.arange(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1) * step


def _position(values, lo, hi, scale):
    v = np.asarray(values, dtype=np.float64)
    if scale == "log":
        with np.errstate(divide="ignore", invalid="ignore"):
            return (np.log10(np.maximum(v, lo)) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
    return (v - lo) / (hi - lo)


def _range(values, vmin, vmax, scale):
    finite = np.asarray(values, dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    if scale == "log":
        finite = finite[finite > 0]
    lo = vmin if vmin is not None else (float(finite.min()) if finite.size else 1.0)
    hi = vmax if vmax is not None else (float(finite.max()) if finite.size else 1.0)
    if scale == "log":
        lo = max(lo, hi * 1e-4, 1e-300)
    elif vmin is None:
        lo = min(lo, 0.0) if lo < 0.25 * hi else lo
    if not hi > lo:
        hi = lo + (abs(lo) if lo else 1.0)
    return lo, hi


def _label(v: float) -> str:
    if v == 0:
        return "0"
    if abs(v) >= 100:
        return f"{v:.0f}"
    if abs(v) >= 1:
        return f"{v:.3g}"
    return f"{v:.2g}"


def false_colour(values, *, unit: str = "", vmin: float | None = None, vmax: float | None = None,
                 scale: str = "linear", isolines: bool = True, title: str | None = None,
                 labels=(), legend_height: int | None = None) -> np.ndarray:
    """A false-colour picture of ``values`` with its scale, as 8-bit sRGB.

    Parameters
    ----------
    values : (H, W) array_like
        The field, row 0 at the top; NaN where there is none (drawn grey).
    unit : str
        Written above the scale (``"lx"``, ``"cd/m2"``).
    vmin, vmax : float, optional
        The scale's range; default the values' (log: at most 4 decades below
        the maximum; linear: from 0 when the minimum is under a quarter of the
        maximum).
    scale : {"linear", "log"}
    isolines : bool
        Dark lines where the field crosses a tick value.
    title : str, optional
        A line written under the picture (the figures of a work plane).
    labels : sequence of (row, col, text)
        Texts written centred at those pixels (the values at grid points).
    legend_height : int, optional
        Pixels of the colour bar; default the picture's height, at least 160.

    Returns
    -------
    (H2, W2, 3) uint8
        The picture, the scale to its right, the title below.
    """
    from PIL import Image, ImageDraw, ImageFont

    if scale not in SCALES:
        raise ValueError(f"scale must be one of {SCALES}, got {scale!r}")
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or min(v.shape) < 1:
        raise ValueError(f"values must be a non-empty (H, W) array, got shape {v.shape}")
    lo, hi = _range(v, vmin, vmax, scale)
    ticks = nice_ticks(lo, hi, scale)
    rgb = colour_scale(_position(v, lo, hi, scale))
    rgb[~np.isfinite(v)] = _NAN_GREY
    if isolines and len(ticks):
        band = np.where(np.isfinite(v), np.searchsorted(ticks, v), -1)
        edge = np.zeros(v.shape, dtype=bool)
        edge[:, 1:] |= (band[:, 1:] != band[:, :-1]) & (band[:, 1:] >= 0) & (band[:, :-1] >= 0)
        edge[1:, :] |= (band[1:, :] != band[:-1, :]) & (band[1:, :] >= 0) & (band[:-1, :] >= 0)
        rgb[edge] *= 0.25
    h, w = v.shape
    font = ImageFont.load_default()
    bar_h = legend_height or max(h, 160)
    bar_w, margin = 18, 8
    text_w = 8 + max(int(font.getlength(_label(t))) for t in ticks) if len(ticks) else 40
    text_w = max(text_w, int(font.getlength(unit)) + 4 if unit else 0)
    top = 22                           # room for the unit above the bar
    title_h = 18 * (len(title.splitlines()) if title else 0)
    W = w + margin + bar_w + text_w + margin
    if title:
        W = max(W, 8 + max(int(font.getlength(line)) for line in title.splitlines()))
    H = max(h, top + bar_h + 10) + title_h + (6 if title else 0)
    canvas = Image.new("RGB", (W, H), (255, 255, 255))
    canvas.paste(Image.fromarray(np.round(rgb * 255).astype(np.uint8)), (0, 0))
    draw = ImageDraw.Draw(canvas)
    for r, c, text in labels:
        tw = font.getlength(text)
        x0, y0 = c - tw / 2, r - 6
        draw.rectangle([x0 - 1, y0 - 1, x0 + tw + 1, y0 + 12], fill=(255, 255, 255))
        draw.text((x0, y0), text, fill=(0, 0, 0), font=font)
    bx = w + margin
    pos = 1 - (np.arange(bar_h) + 0.5) / bar_h          # top of the bar is the maximum
    bar = colour_scale(pos)[:, None, :].repeat(bar_w, axis=1)
    canvas.paste(Image.fromarray(np.round(bar * 255).astype(np.uint8)), (bx, top))
    draw.rectangle([bx - 1, top - 1, bx + bar_w, top + bar_h], outline=(0, 0, 0))
    if unit:
        draw.text((bx, 4), unit, fill=(0, 0, 0), font=font)
    for t in ticks:
        y = top + (1 - float(_position(t, lo, hi, scale))) * (bar_h - 1)
        draw.line([bx + bar_w, y, bx + bar_w + 4, y], fill=(0, 0, 0))
        draw.text((bx + bar_w + 6, y - 6), _label(t), fill=(0, 0, 0), font=font)
    if title:
        draw.multiline_text((4, max(h, top + bar_h + 10) + 4), title, fill=(0, 0, 0), font=font,
                            spacing=6)
    return np.asarray(canvas, dtype=np.uint8)


def grid_picture(grid_values, *, cell: int = 48, **kw) -> np.ndarray:
    """:func:`false_colour` of values on a regular grid of points (a work plane).

    The points sit at the centres of ``cell``-pixel squares; between them the
    field is interpolated bilinearly (NaN points filled from their nearest
    neighbour for that, then drawn grey over their own square), and each
    point's value is written on it where the squares are wide enough.

    Parameters
    ----------
    grid_values : (nz, nx) array_like
        Row 0 at the top of the picture; NaN at dropped points.
    cell : int
        Pixels per grid cell.
    **kw
        Passed to :func:`false_colour` (``unit``, ``title``, ``scale``...).
    """
    g = np.asarray(grid_values, dtype=np.float64)
    ny, nx = g.shape
    ok = np.isfinite(g)
    filled = g.copy()
    if not ok.all() and ok.any():
        rr, cc = np.nonzero(ok)
        br, bc = np.nonzero(~ok)
        nearest = np.argmin((br[:, None] - rr) ** 2 + (bc[:, None] - cc) ** 2, axis=1)
        filled[br, bc] = g[rr[nearest], cc[nearest]]
    # pixel centres in grid coordinates (point k at k), clamped at the outer half cells
    ys = np.clip((np.arange(ny * cell) + 0.5) / cell - 0.5, 0, ny - 1)
    xs = np.clip((np.arange(nx * cell) + 0.5) / cell - 0.5, 0, nx - 1)
    y0 = np.minimum(ys.astype(np.int64), max(ny - 2, 0))
    x0 = np.minimum(xs.astype(np.int64), max(nx - 2, 0))
    y1, x1 = np.minimum(y0 + 1, ny - 1), np.minimum(x0 + 1, nx - 1)
    fy, fx = (ys - y0)[:, None], (xs - x0)[None, :]
    img = (filled[y0][:, x0] * (1 - fy) * (1 - fx) + filled[y0][:, x1] * (1 - fy) * fx
           + filled[y1][:, x0] * fy * (1 - fx) + filled[y1][:, x1] * fy * fx)
    img[np.repeat(np.repeat(~ok, cell, axis=0), cell, axis=1)] = np.nan
    labels = []
    if cell >= 36:
        labels = [(r * cell + cell // 2, c * cell + cell // 2, f"{g[r, c]:.0f}")
                  for r in range(ny) for c in range(nx) if ok[r, c]]
    kw.setdefault("vmin", float(np.nanmin(g)) if ok.any() else None)
    return false_colour(img, labels=labels, **kw)
