"""Memory a run will need, checked against the memory there is, before the work.

A run that asks for more memory than the machine has must not rely on
``MemoryError``: without an address-space limit the kernel's OOM killer ends
it (and other work with it) instead. :func:`check_memory` estimates the
largest allocations of a run from its patch count and settings, once the mesh
is known and before the form factors, and refuses with one line giving the
estimate, the memory available and what would fit.

The model, bytes (``P`` patches, hemicube resolution ``r``):

* form factors, stored: ``nnz`` float32 values and int32 column indices, 8 B
  each, twice while the matrix is assembled (the builder's arrays, sized 10%
  over a sampled estimate, then the CSR matrix): 16 B per nonzero; with
  ``matrix_free`` none. The iterative solvers use the matrix as it is (the
  dense direct solver, O(P^2), runs only up to 2000 patches). Measured: the
  peak resident memory of a whole Cornell box solve at 6018 patches
  (1.37e7 nonzeros) rose 177 MB over the loaded program, 13.6 B per
  nonzero; the model says 230 MB. A row sees about ``V = FILL * P`` patches through
  ``N = 3 r^2`` pixels, and resolves ``PIXEL_FILL * V N / (V + N)`` of them:
  about ``V`` when the pixels are many, at most ``N``.
* hemicube buffers: one dense float32 chunk of 256 rows while the matrix is
  assembled, and a depth and an item buffer (8 B) per pixel per thread.
* the image: ``width * height`` pixels, 3 float32 channels, with the
  rasteriser's per-pixel buffers (taken as 64 B per pixel).
* the lightmap: ``resolution^2`` texels, float32 RGB plus coverage and the
  8-bit display copy (taken as 40 B per texel).
* the exact method (``resolution`` None) builds its pair list whole
  (:mod:`radiosity.formfactors.exact`): per facing pair an int64 column, a
  bool and a float64 value (17 B), then for the pairs that need rays (at most
  half: one per unordered pair) four int64 indices (16 B per pair), then the
  float32/int32 CSR copy (8 B): 41 B per nonzero, not 16; plus one chunk of
  2^20 visibility rays (origin, direction, length, weight, hit flag: 37 B a ray).
* h-refinement (``refine_rows`` > 0, :mod:`radiosity.refine.gather`): each
  gather builds the element-to-patch rows it needs as a CSR matrix, with as
  many nonzeros per row as a patch row (the same hemicube) and 16 B each while
  assembled, for up to ``max_elements`` rows at once (the first gather takes
  every element, the conforming closure up to the budget), while the patch
  matrix is still held; gathering the emitting patches exactly (the default)
  adds per element and emitting patch a float64 form factor, visibility and
  mask and a (3,) float64 difference vector (56 B); and the element
  quadtree, mesh and values (taken as 1024 B per element).

Hierarchical radiosity (``method="hierarchical"``, :func:`check_hierarchical_memory`)
stores no matrix: links in flat arrays (12 B an element link, 24 B a cluster
link; taken as 24 B, with room for the refinement's candidate lists) up to
its link budget ``max_links``, and per element its geometry, tree, radiosity
and the solve's gather vectors (taken as 200 B); the elements are bounded by
``4/3`` of the scene's area over the minimum element area, and by the links
(an element is made only to receive or send a link), plus the root elements.
The default budget (:func:`default_max_links`) is half the memory available
at 64 B a link, so a run reaching it stops refining (and says so) well before
the memory runs out.

Calibration, the Cornell box (a closed room, the densest case: every patch
sees most of the others). Full matrices at the default resolution,
``nnz / P^2``: 0.454 at 301 patches, 0.436 at 992, 0.395 at 3016 (3.59e6
nonzeros), 0.377 at 6018 (the model: 0.425, 0.421, 0.412, 0.400). Rows
sampled (48) where the pixels limit them, nonzeros per row measured and
modelled: 3016 patches at r = 32, 769 and 860; at r = 16, 362 and 432; 11977
at r = 32, 1480 and 1726; at r = 64, 3132 and 3422; at r = 128, 49928
patches: 12569 and 14073, 99995: 18926 and 21068, 199921: 23471 and 28011
(4.7e9 nonzeros: 75 GB). The model errs high (by up
to 20%) where the pixels limit a row, and by at most 7% either way on coarse
meshes.
"""

from __future__ import annotations

import os
import resource

from ..errors import RadiosityError

__all__ = ["OutOfMemory", "MemoryEstimate", "estimate", "available_memory", "check_memory",
           "estimate_hierarchical", "check_hierarchical_memory", "default_max_links",
           "FILL", "PIXEL_FILL"]

FILL = 0.5                  # patches a row sees / P: Cornell box (closed room), measured
PIXEL_FILL = 0.85           # how many of them the hemicube's pixels resolve, see above
BYTES_PER_NONZERO = 2 * 8   # float32 value + int32 index, twice while assembling
CHUNK_ROWS = 256            # rows of the dense chunk the matrix is assembled from
BYTES_PER_PIXEL = 64
BYTES_PER_TEXEL = 40
PER_PATCH = 2048            # mesh, solver vectors, shading: generous per patch
BYTES_PER_EXACT_PAIR = 17 + 16 + 8   # exact: pair list, ray pairs, the CSR copy
EXACT_RAY_CHUNK = (1 << 20) * 37     # exact: one chunk of visibility rays
BYTES_PER_EMITTER_PAIR = 56          # h-refinement: element x emitting patch temporaries
PER_ELEMENT = 1024                   # h-refinement: quadtree, element mesh, values
BYTES_PER_LINK = 24                  # hierarchical: a link (12 or 24 B) with candidates
BYTES_PER_HIER_ELEMENT = 200         # hierarchical: geometry, tree, B, gather vectors
DEFAULT_LINK_BYTES = 64              # hierarchical: the default budget's bytes a link
GIB = 2 ** 30


class OutOfMemory(RadiosityError):
    """A run needs (or ran out of) more memory than there is; the message says which part."""


class MemoryEstimate(dict):
    """Bytes per part of a run (``form_factors``, ``hemicube``, ``image``, ...)."""

    @property
    def total(self) -> int:
        return int(sum(self.values()))


def form_factor_nonzeros(n_patches: int, resolution: int | None) -> int:
    """Estimated nonzeros of the ``(P, P)`` form factor matrix (see the module notes).

    ``resolution`` None: no hemicube (the exact method), no pixel limit.
    """
    visible = FILL * n_patches
    if not resolution:
        return int(n_patches * max(visible, 1.0))
    pixels = 3 * resolution ** 2
    per_row = PIXEL_FILL * visible * pixels / (visible + pixels)
    return int(n_patches * max(per_row, 1.0))


def _row_nonzeros(n_patches: int, resolution: int | None) -> float:
    """Nonzeros of one hemicube row over ``n_patches`` receivers (see the module notes)."""
    visible = FILL * n_patches
    if not resolution:
        return max(visible, 1.0)
    pixels = 3 * resolution ** 2
    return max(PIXEL_FILL * visible * pixels / (visible + pixels), 1.0)


def estimate(n_patches: int, resolution: int | None, *, matrix_free: bool = False,
             width: int = 256, height: int = 256, lightmap_resolution: int | None = None,
             threads: int | None = None, refine_rows: int = 0,
             emitter_patches: int = 0) -> MemoryEstimate:
    """The largest allocations of a run, in bytes, by part.

    ``resolution`` None: the exact method. ``refine_rows``: the most elements
    an h-refinement gathers at once (its element budget; 0: no refinement),
    ``emitter_patches`` the emitting patches it gathers exactly.
    """
    threads = threads or os.cpu_count() or 1
    parts = MemoryEstimate()
    exact = not resolution and n_patches > 0
    per_nonzero = BYTES_PER_EXACT_PAIR if exact else BYTES_PER_NONZERO
    parts["form_factors"] = 0 if matrix_free else \
        per_nonzero * form_factor_nonzeros(n_patches, resolution)
    if exact and not matrix_free:
        parts["exact_rays"] = EXACT_RAY_CHUNK
    chunk = 0 if matrix_free else CHUNK_ROWS * n_patches * 4
    parts["hemicube"] = chunk + threads * 3 * (resolution or 0) ** 2 * 8
    parts["patches"] = PER_PATCH * n_patches
    parts["image"] = BYTES_PER_PIXEL * width * height
    if lightmap_resolution:
        parts["lightmap"] = BYTES_PER_TEXEL * lightmap_resolution ** 2
    if refine_rows > 0:
        # the element rows go through a hemicube (the exact method too: refine's own)
        per_row = _row_nonzeros(n_patches, resolution or 256)
        parts["refine"] = int(refine_rows * (BYTES_PER_NONZERO * per_row + PER_ELEMENT
                                             + BYTES_PER_EMITTER_PAIR * emitter_patches))
    return parts


def available_memory() -> int | None:
    """Bytes this process may still allocate: MemAvailable, capped by RLIMIT_AS; None: unknown."""
    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (OSError, ValueError):
        soft = resource.RLIM_INFINITY
    if soft != resource.RLIM_INFINITY:
        left = soft - _address_space_used()
        avail = left if avail is None else min(avail, left)
    return None if avail is None else max(int(avail), 0)


def _address_space_used() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _gib(n: float) -> str:
    return f"{n / GIB:.1f} GiB" if n >= GIB else f"{n / 2 ** 20:.0f} MiB"


def _patches_that_fit(budget: float, **options) -> int:
    """The largest patch count whose whole estimate fits ``budget`` (bisection; 0: none)."""
    lo, hi = 0, 1 << 30
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if estimate(mid, **options).total <= budget:
            lo = mid
        else:
            hi = mid - 1
    return lo


def check_memory(n_patches: int, resolution: int | None, *, matrix_free: bool = False,
                 width: int = 256, height: int = 256, lightmap_resolution: int | None = None,
                 available: int | None = None, refine_rows: int = 0,
                 emitter_patches: int = 0,
                 suggest_matrix_free: bool = True) -> MemoryEstimate:
    """Refuse (OutOfMemory) a run whose estimate exceeds the available memory.

    ``suggest_matrix_free`` False: the caller needs the matrix (the advice
    names fewer patches only).

    ``available`` None: :func:`available_memory` (an unknown amount refuses
    nothing). Returns the estimate.
    """
    options = dict(resolution=resolution, matrix_free=matrix_free, width=width, height=height,
                   lightmap_resolution=lightmap_resolution, refine_rows=refine_rows,
                   emitter_patches=emitter_patches)
    parts = estimate(n_patches, **options)
    if available is None:
        available = available_memory()
    if available is None or parts.total <= available:
        return parts
    biggest = max(parts, key=parts.get)
    what = {"form_factors": f"the form factors of {n_patches} patches",
            "exact_rays": f"the visibility rays of the exact form factors of {n_patches} "
                          "patches",
            "hemicube": f"the hemicube buffers of {n_patches} patches",
            "refine": f"the h-refinement of up to {refine_rows} elements",
            "patches": f"the data of {n_patches} patches",
            "image": f"the {width}x{height} image",
            "lightmap": f"the {lightmap_resolution}x{lightmap_resolution} lightmap"}[biggest]
    if biggest == "refine":
        rest = parts.total - parts["refine"]
        per = parts["refine"] / refine_rows
        fit = int(max(available - rest, 0) / per)
        advice = (f"a --max-elements of about {fit} would fit" if fit > n_patches else
                  "fewer patches (--patches)") + ", or no --adaptive h"
    elif biggest in ("form_factors", "exact_rays", "hemicube", "patches"):
        fit = _patches_that_fit(available, **options)
        advice = (f"about {fit} patches would fit (--patches)" if fit else "fewer patches") + \
            ("" if matrix_free or not suggest_matrix_free else
             ", or --matrix-free with --solver progressive (no stored matrix)")
    elif biggest == "image":
        advice = "a smaller --width/--height would fit"
    else:
        side = int((max(available - (parts.total - parts[biggest]), 0) / BYTES_PER_TEXEL) ** 0.5)
        advice = f"a --lightmap-resolution of {max(side // 16 * 16, 16)} or less would fit"
    raise OutOfMemory(f"not enough memory: the run needs about {_gib(parts.total)} "
                      f"({_gib(parts[biggest])} for {what}), {_gib(available)} is available; "
                      f"{advice}")


def default_max_links(available: int | None = None) -> int | None:
    """The default link budget of hierarchical radiosity: half the memory at 64 B a link.

    ``available`` None: :func:`available_memory`; None when that is unknown (no budget).
    """
    if available is None:
        available = available_memory()
    if available is None:
        return None
    return max(int(available * 0.5 / DEFAULT_LINK_BYTES), 1)


def hierarchical_elements(n_roots: int, min_area_fraction: float, max_links: int | None) -> int:
    """Most elements a hierarchical run can make (see the module notes)."""
    by_area = int(min(4.0 / 3.0 / max(min_area_fraction, 1e-300), 1e15))
    bound = by_area if max_links is None else min(by_area, int(max_links))
    return int(n_roots) + bound


def estimate_hierarchical(n_roots: int, min_area_fraction: float, max_links: int | None, *,
                          width: int = 256, height: int = 256,
                          lightmap_resolution: int | None = None) -> MemoryEstimate:
    """The largest allocations of a hierarchical run, in bytes, by part.

    ``max_links`` None: no budget; the links are then bounded like the elements
    (each element receives a few), taken as 16 per element.
    """
    elements = hierarchical_elements(n_roots, min_area_fraction, max_links)
    links = max_links if max_links is not None else 16 * elements
    parts = MemoryEstimate()
    parts["links"] = BYTES_PER_LINK * int(links)
    parts["elements"] = BYTES_PER_HIER_ELEMENT * elements
    parts["image"] = BYTES_PER_PIXEL * width * height
    if lightmap_resolution:
        parts["lightmap"] = BYTES_PER_TEXEL * lightmap_resolution ** 2
    return parts


def check_hierarchical_memory(n_roots: int, min_area_fraction: float, max_links: int | None, *,
                              width: int = 256, height: int = 256,
                              lightmap_resolution: int | None = None,
                              available: int | None = None) -> MemoryEstimate:
    """Refuse (OutOfMemory) a hierarchical run whose estimate exceeds the available memory.

    ``available`` None: :func:`available_memory` (an unknown amount refuses
    nothing). Returns the estimate.
    """
    parts = estimate_hierarchical(n_roots, min_area_fraction, max_links, width=width,
                                  height=height, lightmap_resolution=lightmap_resolution)
    if available is None:
        available = available_memory()
    if available is None or parts.total <= available:
        return parts
    biggest = max(parts, key=parts.get)
    rest = parts.total - parts[biggest]
    room = max(available - rest, 0)
    if biggest == "links" and max_links is not None:
        what = f"{max_links} links"
        advice = f"a --max-links of about {int(room / BYTES_PER_LINK)} would fit"
    elif biggest == "links":
        what = f"the links of up to {hierarchical_elements(n_roots, min_area_fraction, None)} " \
               "elements"
        fit = available / (BYTES_PER_HIER_ELEMENT + 16 * BYTES_PER_LINK) - n_roots
        advice = (f"a --min-area of about {4.0 / 3.0 / fit:.2g} would fit" if fit > 0 else
                  "a simpler scene") + \
            f", or a --max-links of about {int(available * 0.5 / DEFAULT_LINK_BYTES)}"
    elif biggest == "elements":
        what = f"up to {hierarchical_elements(n_roots, min_area_fraction, max_links)} elements"
        fit = room / BYTES_PER_HIER_ELEMENT - n_roots
        advice = (f"a --min-area of about {4.0 / 3.0 / fit:.2g} would fit" if fit > 0 else
                  "a simpler scene") + ", or a lower --max-links"
    elif biggest == "image":
        what = f"the {width}x{height} image"
        advice = "a smaller --width/--height would fit"
    else:
        what = f"the {lightmap_resolution}x{lightmap_resolution} lightmap"
        side = int((room / BYTES_PER_TEXEL) ** 0.5)
        advice = f"a --lightmap-resolution of {max(side // 16 * 16, 16)} or less would fit"
    raise OutOfMemory(f"not enough memory: the run needs about {_gib(parts.total)} "
                      f"({_gib(parts[biggest])} for {what}), {_gib(available)} is available; "
                      f"{advice}")
