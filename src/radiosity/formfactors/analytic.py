"""Transitional alias, to be deleted: this module was split into :mod:`.closed_forms`
(the closed-form catalogue) and :mod:`.lambert` (Lambert's contour integral).

Only :mod:`radiosity.refine.gather` still imports :func:`point_to_polygons` from
here; once it imports ``radiosity.formfactors.lambert.point_to_polygons``, remove
this file.
"""

from .lambert import point_to_polygons

__all__ = ["point_to_polygons"]
