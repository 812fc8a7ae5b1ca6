"""Form factors: F_ij, the fraction of energy leaving patch i that reaches patch j.

Every method returns a scipy.sparse CSR float32 (P, P) matrix for a mesh;
:func:`form_factors` picks one by name.
"""

from __future__ import annotations

from .aggregate import surface_view_factors
from .hemicube import HemicubeRows, delta_form_factors, hemicube_form_factors

__all__ = ["form_factors", "hemicube_form_factors", "HemicubeRows", "delta_form_factors",
           "METHODS", "surface_view_factors"]

METHODS = ("hemicube",)


def form_factors(mesh, method: str = "hemicube", *, resolution: int = 256, progress=None):
    """Patch-to-patch form factor matrix of ``mesh`` by ``method``."""
    if method == "hemicube":
        return hemicube_form_factors(mesh, resolution, progress=progress)
    raise ValueError(f"unknown form factor method '{method}' (choose from {', '.join(METHODS)})")
