"""The light model: point, spot and directional lights (:mod:`.punctual`) and the sky (:mod:`.sky`).

The punctual lights' names are re-exported here, as the scene model uses
them: ``from radiosity.lights import PointLight``.
"""

from .punctual import (
    PointLight, SpotLight, DirectionalLight, Light, LIGHT_KINDS, parse_light, parse_sun, sun_direction,
    light_from_gltf, light_power,
)

__all__ = [
    "PointLight", "SpotLight", "DirectionalLight", "Light", "LIGHT_KINDS", "parse_light", "parse_sun",
    "sun_direction", "light_from_gltf", "light_power",
]
