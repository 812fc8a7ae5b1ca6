"""Materials: Lambertian reflectance (rho in [0, 1), capped at :data:`MAX_REFLECTANCE`),
emission as radiance (W sr^-1 m^-2), a specular part, glass transmission, textures."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import SceneError
from .texture import check_texture

__all__ = ["MAX_REFLECTANCE", "Material"]


#: The diffuse reflectance a material of reflectance 1 or more gets (glTF
#: ``baseColorFactor`` [1, 1, 1], MTL ``Kd 1 1 1``: "white"). 1 is not physical
#: (no real diffuse surface reflects all the light; white paint is 0.8-0.9,
#: Spectralon 0.99) and makes a closed scene's radiosity equation singular. At
#: 0.95 a closed room of it amplifies its light 1 / (1 - 0.95) = 20 times and
#: a Jacobi sweep shrinks the error at least 0.95 times, so the solve reaches a
#: relative change of 1e-6 within ln(1e-6) / ln(0.95) = 270 sweeps and the
#: hierarchical solve's 1e-4 within 180, inside every solver's default limit
#: (10,000 sweeps; 500 hierarchical); 0.99 would need 1,375 and 916.
MAX_REFLECTANCE = 0.95


def _rgb(value, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.size != 3:
        raise SceneError(f"{what} must be one number or three (RGB), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{what} is not finite: {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Material:
    """A Lambertian material with optional emission and a specular part.

    Parameters
    ----------
    name : str
    diffuse : (3,) array_like
        Diffuse reflectance rho per RGB channel, each in [0, 1). Where a
        channel is 1 or more (a "white" that reflects everything, which the
        radiosity equation cannot take in a closed scene), every channel is
        capped at :data:`MAX_REFLECTANCE`, with one warning.
    emission : (3,) array_like
        Emitted radiance L_e per RGB channel, >= 0.
    specular : (3,) array_like
        Specular reflectance (MTL ``Ks``), used only by the specular render pass.
    shininess : float
        Phong exponent (MTL ``Ns``).
    illum : int or None
        MTL illumination model, kept as read.
    texture : (H, W, 3) array_like, optional
        A diffuse-reflectance map, *linear* RGB in [0, 1], row 0 at the top
        (MTL ``map_Kd``, glTF ``baseColorTexture``, decoded from sRGB by the
        readers: :func:`radiosity.scene.texture.srgb_to_linear`). The reflectance at
        texture coordinate ``uv`` is ``diffuse * texture(uv)``, capped at
        :data:`MAX_REFLECTANCE` (:attr:`albedo_texture`): ``diffuse`` is the
        factor that multiplies the map (glTF ``baseColorFactor``, MTL ``Kd``),
        in [0, 1] (a factor of 1 is not capped: only the product is), and the
        colour a surface without texture coordinates gets. A surface of this
        material needs ``Surface.uv`` to show the map.
    emission_texture : (H, W, 3) array_like, optional
        An emission map, linear RGB in [0, 1], row 0 at the top (MTL
        ``map_Ke``, glTF ``emissiveTexture``, decoded from sRGB by the
        readers). The emitted radiance at ``uv`` is ``emission *
        emission_texture(uv)`` (:attr:`emission_map`): ``emission`` is the
        factor (glTF ``emissiveFactor`` x ``emissiveStrength``, MTL ``Ke``),
        and what a surface without texture coordinates emits. It uses the
        surface's ``uv``, as ``texture`` does.
    transmission : (3,) array_like, default 0
        Thin-pane transmittance T per RGB channel, in [0, 1]: the fraction of
        the light reaching the surface (either side) that passes straight
        through it, undeviated, Fresnel reflection at both faces folded in (MTL
        ``Tf`` under ``illum`` 4, 6, 7 or 9, or ``1 - d``; glTF
        ``KHR_materials_transmission`` times ``baseColorFactor``: see
        docs/glass.md). Shadow rays from lights and the sky cross such a
        surface attenuated by T (:meth:`radiosity.rays.RayScene.transmittance`);
        the view pass shows what lies behind it times T
        (:mod:`radiosity.raster.specular`); between patches it is an ordinary
        opaque occluder. Where ``diffuse + transmission`` exceeds 1 in a channel
        (reflected plus transmitted light more than arrives), the diffuse
        reflectance is lowered to ``1 - transmission``, with a warning.
    ior : float, default 1.5
        Index of refraction (MTL ``Ni``, glTF ``KHR_materials_ior``), in [1, 10];
        gives the Fresnel reflection of a transmitting surface in the view pass.
    """

    name: str
    diffuse: np.ndarray = field(default_factory=lambda: np.full(3, 0.5))
    emission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    specular: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shininess: float = 0.0
    illum: int | None = None
    texture: np.ndarray | None = field(default=None, repr=False, compare=False)
    emission_texture: np.ndarray | None = field(default=None, repr=False, compare=False)
    transmission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ior: float = 1.5

    def __post_init__(self):
        d = _rgb(self.diffuse, f"material '{self.name}': diffuse reflectance")
        if self.texture is not None:
            tex = check_texture(self.texture, f"material '{self.name}'")
            object.__setattr__(self, "texture", tex)
            if np.any(d > 1):
                raise SceneError(f"material '{self.name}': the factor {d.tolist()} that "
                                 "multiplies its texture must lie in [0, 1]")
            # the factor multiplies the map; the product is what is capped
            albedo = np.minimum(tex * d.astype(np.float32), np.float32(MAX_REFLECTANCE))
            albedo.setflags(write=False)
            object.__setattr__(self, "_albedo", albedo)
            d = np.minimum(d, MAX_REFLECTANCE)
        e = _rgb(self.emission, f"material '{self.name}': emission")
        s = _rgb(self.specular, f"material '{self.name}': specular reflectance")
        if np.any(d < 0):
            raise SceneError(
                f"material '{self.name}': diffuse reflectance {d.tolist()} is negative "
                "(it must lie in [0, 1))"
            )
        if np.any(d >= 1):
            # clamping every channel (not only those >= 1) keeps their order
            capped = np.minimum(d, MAX_REFLECTANCE)
            warnings.warn(f"material '{self.name}': diffuse reflectance {d.tolist()} is 1 or "
                          f"more (no diffuse surface reflects all the light): capped at "
                          f"{capped.tolist()}, so that the radiosity equation converges",
                          stacklevel=3)
            d = capped
        if np.any(e < 0):
            raise SceneError(f"material '{self.name}': emission {e.tolist()} is negative")
        if np.any(s < 0) or np.any(s > 1):
            # Kd + Ks >= 1 is common in exported MTL files; the radiosity solve
            # only sees Kd, so only the specular value itself is checked here
            raise SceneError(f"material '{self.name}': specular reflectance {s.tolist()} "
                             "must lie in [0, 1]")
        t = _rgb(self.transmission, f"material '{self.name}': transmission")
        if np.any(t < 0) or np.any(t > 1):
            raise SceneError(f"material '{self.name}': transmission {t.tolist()} must lie in "
                             "[0, 1]")
        if np.any(d + t > 1):
            # transmitted plus reflected light would exceed what arrives: keep the
            # light the pane passes (what glass is for), lower its reflectance
            lowered = np.minimum(d, 1.0 - t)
            warnings.warn(f"material '{self.name}': diffuse reflectance {d.tolist()} plus "
                          f"transmission {t.tolist()} exceeds 1: reflectance lowered to "
                          f"{lowered.tolist()}", stacklevel=3)
            d = lowered
        try:
            ior = float(self.ior)
        except (TypeError, ValueError):
            raise SceneError(f"material '{self.name}': index of refraction {self.ior!r} is "
                             "not a number") from None
        if not (1.0 <= ior <= 10.0):
            raise SceneError(f"material '{self.name}': index of refraction {self.ior} must "
                             "lie in [1, 10]")
        object.__setattr__(self, "ior", ior)
        shin = float(self.shininess)
        if not np.isfinite(shin) or shin < 0:
            raise SceneError(f"material '{self.name}': shininess {self.shininess} must be >= 0")
        for attr, val in (("diffuse", d), ("emission", e), ("specular", s),
                          ("transmission", t)):
            val.setflags(write=False)
            object.__setattr__(self, attr, val)
        object.__setattr__(self, "shininess", shin)
        if self.emission_texture is not None:
            etex = check_texture(self.emission_texture, f"material '{self.name}': emission")
            object.__setattr__(self, "emission_texture", etex)
            # radiance is not capped: only the reflectance has a physical bound
            emap = np.ascontiguousarray(etex * e.astype(np.float32))
            emap.setflags(write=False)
            object.__setattr__(self, "_emission_map", emap)

    @property
    def is_emitter(self) -> bool:
        return bool(np.any(self.emission > 0))

    @property
    def is_transmitting(self) -> bool:
        """Whether any channel of ``transmission`` is above 0 (glass)."""
        return bool(np.any(self.transmission > 0))

    @property
    def albedo_texture(self) -> np.ndarray | None:
        """(H, W, 3) float32 reflectance map ``min(diffuse * texture, MAX_REFLECTANCE)``,
        or None without a texture."""
        return getattr(self, "_albedo", None)

    @property
    def emission_map(self) -> np.ndarray | None:
        """(H, W, 3) float32 emitted-radiance map ``emission * emission_texture``,
        W sr^-1 m^-2, or None without an emission texture."""
        return getattr(self, "_emission_map", None)
