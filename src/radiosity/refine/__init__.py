"""A-posteriori refinement: improve the mesh after a solve.

- ``h``: split elements where the solved radiosity varies, gathering each new
  element's radiosity from the patch solution (:func:`refine_h`);
- ``r``: move the mesh lines of each surface toward where the radiosity
  changes, for a second solve (:func:`refine_r`).

Refinement comes after the solver in the data flow: it reads a solution, and it
uses the form factor and ray stages to gather. A-priori meshing (uniform,
discontinuity) lives in :mod:`radiosity.meshing` and knows nothing of it.

Modules: :mod:`.h` and :mod:`.r` (the two refinements), :mod:`.gather`
(element radiosity from the patch solution), :mod:`.topology` (element groups,
T-vertices and the conforming closure both refinements end with).
"""

from .h import refine_h
from .r import refine_r

__all__ = ["refine_h", "refine_r"]
