"""Light groups and relighting: solve once per group, mix any strengths afterwards.

The radiosity equation ``B = E + R F B`` is linear in the emission ``E``, and
so is everything after it (the lights' direct irradiance, the element
radiosity, the shaded image, the sky seen past the surfaces, the specular
view pass). The emitters of a scene -- emissive materials, punctual lights
and the sky -- are put in named *groups* (by default one per emitting material
and one per light); :func:`solve_basis` solves the radiosity of every element
for each group at unit strength (strength 1 = as the scene gives it), on one
set of form factors, in one solve with the groups stacked as extra channels
(``(P, 3k)`` emission, the reflectance tiled), and renders one image per
group. :func:`relight` then gives the image of any mix -- a strength per
group, a scalar or an RGB colour -- as the weighted sum of the group images
(the same camera), or by rendering the mixed element radiosity (another
camera); no form factor is touched. :func:`save_basis` and :func:`load_basis`
keep a basis in an open ``.npz`` file (docs/relight.md describes the format);
:func:`export_basis` writes a glTF carrying each group's radiance as a vertex
attribute, which the viewer mixes with a slider per group.

The hierarchical solve refines its links by the light, so its basis refines
them once (every group at strength 1) and solves each group alone on them.
Adaptive refinement refines the mesh by the solution, which is not linear in
the strengths: it is refused (OptionsError) rather than mixed approximately.

This module imports only numpy at load time; the solve and rendering stages
come in when a function needs them, so relighting a saved basis with the
camera it was solved for loads no compiled kernel.
"""

from .basis import Basis, check_basis_settings, scene_hash, solve_basis
from .export import display_stops, export_basis
from .files import FORMAT, FORMAT_VERSION, load_basis, read_header, save_basis
from .groups import LightGroup, emitter_names, light_groups, parse_group, parse_strength, scaled_scene
from .mix import relight

__all__ = ["LightGroup", "Basis", "light_groups", "scaled_scene", "solve_basis", "relight",
           "save_basis", "load_basis", "export_basis", "check_basis_settings", "read_header",
           "scene_hash", "emitter_names", "display_stops", "parse_strength", "parse_group",
           "FORMAT", "FORMAT_VERSION"]
