"""A-posteriori refinement: improve the mesh after a solve.

- ``h``: split elements where the solved radiosity varies, gathering each new
  element's radiosity from the patch solution (:func:`refine_h`);
- ``r``: move the mesh lines of each surface toward where the radiosity
  changes, for a second solve (:func:`refine_r`).

Refinement comes after the solver in the data flow: it reads a solution, and it
uses the form factor and ray stages to gather. A-priori meshing (uniform,
discontinuity) lives in :mod:`radiosity.meshing` and knows nothing of it.
"""

from .adaptive import refine_h, refine_r

__all__ = ["refine_h", "refine_r"]
