"""Radiative heat exchange between grey, diffuse, opaque surfaces (the net-radiation method).

Each patch ``i`` (area ``A_i``, emissivity ``eps_i``, reflectance ``1 - eps_i``)
has radiosity ``J_i`` (W m^-2, all the energy leaving it per unit area) and
irradiance ``H_i`` (W m^-2, all arriving)::

    J_i = eps_i sigma T_i^4 + (1 - eps_i) H_i
    H_i = (1 / A_i) sum_j A_j F_ji J_j + F_i,amb sigma T_amb^4
    q_i = J_i - H_i                       (net flux, positive leaving the surface)

the radiosity equation of the lighting solver with ``E = eps sigma T^4`` and
``R = 1 - eps``. The irradiance is written with the *sender's* row of ``F``
(``A_j F_ji``: the energy patch ``j`` sends that lands on ``i``) so that
the balance ``sum_i A_i q_i = Q_amb`` (what the surroundings gain) holds to the solver's precision
whatever the form factors' reciprocity error. ``F_i,amb = 1 - sum_j F_ij`` is
what escapes through openings to black surroundings at ``T_amb``; a closed
scene (no ambient) has its rows scaled to sum to 1, so the numerical leak
(below 1e-4 with ``exact``) is not counted as a loss.

A surface has either a temperature (its patches isothermal, the net flux
unknown) or a net flux (uniform over its patches, the temperatures unknown).
Unknowns: ``J`` on every patch; the system is ``(I - diag(rho) G) J = b`` with
``G = diag(1/A) F^T diag(A)``, ``rho = 1 - eps`` on fixed-temperature patches and
``rho = 1`` on fixed-flux ones. Up to :data:`DENSE_LIMIT` patches it is solved
densely (LU); above, by GMRES on the sparse matrix to a relative residual of 1e-12.

Units: temperatures K, fluxes W m^-2, ``Q = q A`` in W when the scene's
lengths are metres (scene units squared times W m^-2 otherwise).
"""

from __future__ import annotations

import csv
import io as _io
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import RadiosityError

__all__ = ["SIGMA", "SurfaceSpec", "ThermalResult", "read_spec", "parse_spec", "check_spec", "sided_specs",
           "THERMAL_METHODS",
           "solve_thermal", "thermal", "DENSE_LIMIT", "OPEN_LEAK"]

#: Stefan-Boltzmann constant, W m^-2 K^-4 (CODATA 2018, exact in the SI).
SIGMA = 5.670374419e-8

#: Patches up to which the system is solved densely.
DENSE_LIMIT = 4000

#: A surface whose patches' form factor rows sum, area-weighted, to less than
#: ``1 - OPEN_LEAK`` sees an opening: the scene is open and needs an ambient temperature.
OPEN_LEAK = 0.02

COLUMNS = ("surface", "emissivity", "temperature_K", "flux_W_m2")

#: The form factor methods thermal exchange takes: those with a patch-to-patch matrix
#: (:data:`radiosity.formfactors.MATRIX_METHODS`; hierarchical links have none), exact first.
THERMAL_METHODS = ("exact", "hemicube", "raycast")


@dataclass(frozen=True)
class SurfaceSpec:
    """One surface's boundary condition: emissivity and either T (K) or net flux q (W m^-2)."""

    surface: str
    emissivity: float
    temperature: float | None = None
    flux: float | None = None


def _spec_error(error, where: str, msg: str):
    return error(f"{where}: {msg}")


def parse_spec(text: str, source: str = "spec", error: type[Exception] = RadiosityError
               ) -> dict[str, SurfaceSpec]:
    """Read the CSV text ``surface,emissivity,temperature_K,flux_W_m2`` (header required).

    Exactly one of ``temperature_K`` (> 0) and ``flux_W_m2`` (finite, any sign) per
    row; ``emissivity`` in (0, 1]. Raises ``error`` with one line naming the row.
    """
    rows = list(csv.reader(_io.StringIO(text)))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise error(f"{source}: empty (expected the header {','.join(COLUMNS)})")
    header = [c.strip() for c in rows[0]]
    if header != list(COLUMNS):
        raise error(f"{source}: the header must be {','.join(COLUMNS)}, got {','.join(header)}")
    out: dict[str, SurfaceSpec] = {}
    for k, row in enumerate(rows[1:], start=2):
        where = f"{source} row {k}"
        if len(row) != len(COLUMNS):
            raise _spec_error(error, where, f"expected {len(COLUMNS)} columns, got {len(row)}")
        name, e, t, q = (c.strip() for c in row)
        where = f"{where} ({name or 'no name'})"
        if not name:
            raise _spec_error(error, where, "the surface name is empty")
        if name in out:
            raise _spec_error(error, where, "the surface is given twice")
        try:
            eps = float(e)
        except ValueError:
            raise _spec_error(error, where, f"emissivity must be a number, got '{e}'") from None
        if not (0.0 < eps <= 1.0):
            raise _spec_error(error, where, f"emissivity must be in (0, 1], got {e}")
        if bool(t) == bool(q):
            raise _spec_error(error, where, "give exactly one of temperature_K and flux_W_m2")
        try:
            value = float(t or q)
        except ValueError:
            raise _spec_error(error, where, f"{'temperature_K' if t else 'flux_W_m2'} must be "
                              f"a number, got '{t or q}'") from None
        if not math.isfinite(value):
            raise _spec_error(error, where, f"the value must be finite, got {t or q}")
        if t and value <= 0:
            raise _spec_error(error, where, f"temperature_K must be > 0, got {t}")
        out[name] = SurfaceSpec(name, eps, value if t else None, None if t else value)
    return out


def read_spec(path, error: type[Exception] = RadiosityError) -> dict[str, SurfaceSpec]:
    """:func:`parse_spec` of the file at ``path`` (one line if it cannot be read)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: cannot read the surface spec ({e.__class__.__name__}: "
                    f"{getattr(e, 'strerror', None) or e})") from None
    return parse_spec(text, str(path), error)


def _num(x) -> str:
    try:
        return repr(float(x))
    except (TypeError, ValueError):
        return str(x)


def _as_specs(spec) -> dict[str, SurfaceSpec]:
    if isinstance(spec, (str, Path)):
        return read_spec(spec)
    out = {}
    for name, s in dict(spec).items():
        if not isinstance(s, SurfaceSpec):
            s = SurfaceSpec(name, **s) if isinstance(s, dict) else SurfaceSpec(name, *s)
        out[name] = s
    # the same checks as a file's, one line each
    text = ",".join(COLUMNS) + "\n" + "".join(
        f"{n},{_num(s.emissivity)},{'' if s.temperature is None else _num(s.temperature)},"
        f"{'' if s.flux is None else _num(s.flux)}\n" for n, s in out.items())
    return parse_spec(text, "spec")


def check_spec(specs: dict[str, SurfaceSpec], surface_names, error=RadiosityError,
               source: str = "spec") -> None:
    """Every scene surface must be in the spec and every spec row a scene surface.

    No default: an emissivity or temperature guessed for a forgotten surface
    would change every other surface's answer silently.
    """
    names = list(surface_names)
    missing = [n for n in names if n not in specs]
    if missing:
        raise error(f"{source}: no row for surface(s) {', '.join(missing)} (every surface "
                    "needs an emissivity and a temperature or a flux)")
    unknown = [n for n in specs if n not in names]
    if unknown:
        raise error(f"{source}: surface(s) {', '.join(unknown)} not in the scene "
                    f"(its surfaces: {', '.join(names)})")


def sided_specs(specs: dict[str, SurfaceSpec], scene, error=RadiosityError, source: str = "spec"
                ) -> dict[str, SurfaceSpec]:
    """The spec of every surface of a prepared scene, back copies of two-sided surfaces included.

    The rows name the surfaces as the file does (:func:`check_spec` against
    those); the back copy ``"NAME (back)"`` of a two-sided surface
    (:func:`radiosity.scene.expand_two_sided`) exchanges on its own side with
    its front's emissivity and temperature or flux, unless the spec has a row
    of its own for it.
    """
    backs = {s.name: s.back_of for s in scene.surfaces if s.back_of is not None}
    check_spec({k: v for k, v in specs.items() if k not in backs},
               [s.name for s in scene.surfaces if s.back_of is None], error, source)
    out = dict(specs)
    for back, front in backs.items():
        out.setdefault(back, replace(specs[front], surface=back))
    return out


@dataclass
class ThermalResult:
    """Per-surface results, arrays in ``surfaces`` order (SI; areas in scene units^2).

    ``temperature`` is the area mean over the surface's patches (uniform where it
    was given), ``flux`` the area-mean net flux ``Q / A`` (positive leaving),
    ``heat`` ``Q`` (W when lengths are metres). ``ambient_heat`` is what the
    surroundings gain net (0 in a closed scene); ``balance`` is ``sum Q - ambient_heat``.
    Patch arrays: ``patch_temperature``, ``patch_flux``, ``patch_radiosity``.
    """

    surfaces: list
    area: np.ndarray
    emissivity: np.ndarray
    temperature: np.ndarray
    flux: np.ndarray
    heat: np.ndarray
    ambient_temperature: float | None
    ambient_heat: float
    balance: float
    patch_temperature: np.ndarray
    patch_flux: np.ndarray
    patch_radiosity: np.ndarray
    n_patches: int
    solver: str

    @property
    def relative_balance(self) -> float:
        """``|balance|`` over the largest ``|Q|`` (ambient included); 0 when nothing flows."""
        big = max(float(np.abs(self.heat).max(initial=0.0)), abs(self.ambient_heat))
        return abs(self.balance) / big if big > 0 else 0.0

    def rows(self):
        """(surface, area, emissivity, T, q, Q) per surface."""
        return list(zip(self.surfaces, self.area, self.emissivity, self.temperature,
                        self.flux, self.heat))


def solve_thermal(mesh, F, specs, *, ambient_temperature: float | None = None) -> ThermalResult:
    """Net radiative exchange on ``mesh`` with patch form factors ``F``.

    Parameters
    ----------
    mesh : Mesh
        Its ``surface_names`` must all be in ``specs``.
    F : (P, P) sparse or dense
        Patch form factors (row ``i`` from patch ``i``).
    specs : dict of str to SurfaceSpec
    ambient_temperature : float, optional
        Black surroundings (K) that receive and send what passes the openings.
        None: the scene must be closed (each surface's area-weighted row sum of
        ``F`` within :data:`OPEN_LEAK` of 1), and rows are scaled to sum to 1.

    Returns
    -------
    ThermalResult

    Raises
    ------
    RadiosityError
        An open scene without an ambient temperature; a closed scene with no
        surface at a given temperature (the temperatures are then undetermined);
        a given flux that needs a temperature below 0 K.
    """
    check_spec(specs, mesh.surface_names)
    n = mesh.n_patches
    A = np.asarray(mesh.patch_area, dtype=np.float64)
    s_of = np.asarray(mesh.patch_surface)
    names = list(mesh.surface_names)
    ss = [specs[nm] for nm in names]
    eps_s = np.array([s.emissivity for s in ss])
    fixed_t_s = np.array([s.temperature is not None for s in ss])
    T_s = np.array([s.temperature if s.temperature is not None else 0.0 for s in ss])
    q_s = np.array([s.flux if s.flux is not None else 0.0 for s in ss])
    eps, fixed_t = eps_s[s_of], fixed_t_s[s_of]

    Fc = sp.csr_matrix(F, dtype=np.float64)
    rows = np.asarray(Fc.sum(axis=1)).ravel()
    leak = 1.0 - rows
    if ambient_temperature is None:
        # per surface, area-weighted: single patches' rows are noisy where visibility is
        # sampled (exact, partly occluded), their mean over a surface is not
        n_s = len(names)
        s_leak = (np.bincount(s_of, weights=A * leak, minlength=n_s)
                  / np.bincount(s_of, weights=A, minlength=n_s))
        worst = int(np.argmax(s_leak)) if n else 0
        if n and s_leak[worst] > OPEN_LEAK:
            raise RadiosityError(
                f"the scene is open: {s_leak[worst]:.1%} of the radiation leaving "
                f"'{names[worst]}' escapes; give an ambient temperature "
                "(--ambient-temperature K) for the surroundings")
        if not fixed_t.any():
            raise RadiosityError("a closed scene needs at least one surface at a given "
                                 "temperature (with fluxes alone the temperatures are "
                                 "undetermined)")
        # the numerical leak of a closed scene is not a loss: close the rows
        Fc = sp.diags(1.0 / np.where(rows > 0, rows, 1.0)) @ Fc
        f_amb = np.zeros(n)
        eb_amb = 0.0
    else:
        ambient_temperature = float(ambient_temperature)
        if not (math.isfinite(ambient_temperature) and ambient_temperature >= 0):
            raise RadiosityError(f"the ambient temperature must be >= 0 K, got "
                                 f"{ambient_temperature}")
        f_amb = np.clip(leak, 0.0, None)
        eb_amb = SIGMA * ambient_temperature ** 4
    # G J: irradiance from the patches, each sender's energy as its own row says
    G = (sp.diags(1.0 / A) @ Fc.T @ sp.diags(A)).tocsr()
    rho = np.where(fixed_t, 1.0 - eps, 1.0)
    eb = SIGMA * T_s[s_of] ** 4
    b = np.where(fixed_t, eps * eb + (1.0 - eps) * f_amb * eb_amb, q_s[s_of] + f_amb * eb_amb)
    M = sp.identity(n, format="csr") - sp.diags(rho) @ G
    if n <= DENSE_LIMIT:
        solver = "dense LU"
        try:
            J = np.linalg.solve(M.toarray(), b)
        except np.linalg.LinAlgError:
            raise RadiosityError("the thermal system is singular (no surface at a given "
                                 "temperature sees the fixed-flux ones)") from None
    else:
        import scipy.sparse.linalg as spla
        solver = "GMRES"
        J, info = spla.gmres(M, b, rtol=1e-12, atol=0.0, restart=100, maxiter=200)
        res = np.linalg.norm(M @ J - b) / max(np.linalg.norm(b), 1e-300)
        if info != 0 and res > 1e-9:
            raise RadiosityError(f"the thermal solve did not converge (relative residual "
                                 f"{res:.1e})")
    H = G @ J + f_amb * eb_amb
    q = J - H
    # fixed-flux patches: their temperature from J = eps Eb + (1 - eps) H
    eb_p = np.where(fixed_t, eb, (J - (1.0 - eps) * H) / eps)
    if (eb_p < -1e-9 * max(float(np.abs(eb_p).max(initial=0.0)), 1e-300)).any():
        bad = names[s_of[int(np.argmin(eb_p))]]
        raise RadiosityError(f"surface '{bad}': its given flux needs a temperature below 0 K "
                             "(it cannot emit that much less than it receives)")
    T_p = (np.clip(eb_p, 0.0, None) / SIGMA) ** 0.25
    n_s = len(names)
    area = np.bincount(s_of, weights=A, minlength=n_s)
    heat = np.bincount(s_of, weights=A * q, minlength=n_s)
    T_mean = np.bincount(s_of, weights=A * T_p, minlength=n_s) / area
    T_mean = np.where(fixed_t_s, T_s, T_mean)
    amb = float((A * f_amb * (J - eb_amb)).sum())
    return ThermalResult(surfaces=names, area=area, emissivity=eps_s, temperature=T_mean,
                         flux=heat / area, heat=heat, ambient_temperature=ambient_temperature,
                         ambient_heat=amb, balance=float(heat.sum() - amb),
                         patch_temperature=T_p, patch_flux=q, patch_radiosity=J,
                         n_patches=n, solver=solver)


def thermal(scene, spec, *, method: str = "exact", patches: int | None = None,
            max_edge: float | None = None, resolution: int | None = None,
            ambient_temperature: float | None = None, two_sided=None, cluster=None,
            error: type[Exception] = RadiosityError, source: str = "spec") -> ThermalResult:
    """Prepare ``scene`` as every command does, mesh it, compute its patch form factors and
    solve the radiative exchange.

    Parameters
    ----------
    scene : Scene or str
        A Scene, or what :func:`radiosity.load` reads. Two-sided surfaces
        (glTF ``doubleSided``, or ``two_sided``) exchange on both sides, each
        side its own patches and its own row of the result
        (:func:`sided_specs`).
    spec : dict of str to SurfaceSpec (or ``{"emissivity": .., "temperature": ..}`` /
        ``{"emissivity": .., "flux": ..}``), or a path to the CSV
        ``surface,emissivity,temperature_K,flux_W_m2``
    method : {"exact", "hemicube", "raycast"}
    patches, max_edge : optional
        Mesh size (as :func:`radiosity.mesh`); neither: the default patch count.
    resolution : int, optional
        Hemicube resolution (hemicube and raycast).
    ambient_temperature : float, optional
        Black surroundings (K) beyond the openings; see :func:`solve_thermal`.
    two_sided : None, bool or sequence of str
        As :class:`radiosity.pipeline.options.MeshOptions` ``two_sided``.
    cluster : optional
        As :func:`radiosity.formfactors.form_factors` takes it.
    error, source
        The exception raised for a spec that does not fit the scene, and the
        spec's name in its message.
    """
    from ..formfactors import form_factors
    from ..pipeline import stages
    from ..pipeline.options import Settings

    if method not in THERMAL_METHODS:
        raise RadiosityError(f"unknown form factor method '{method}' for thermal exchange "
                             f"(choose from {', '.join(THERMAL_METHODS)})")
    specs = _as_specs(spec)
    if isinstance(scene, (str, Path)):
        from ..io import load_scene
        scene = load_scene(str(scene))
    settings = Settings(method=method, patches=patches, max_edge=max_edge, two_sided=two_sided)
    prepared = stages.prepare_scene(scene, settings)
    specs = sided_specs(specs, prepared.scene, error, source)
    mesh = stages.patch_mesh(prepared)
    F = form_factors(mesh, method, resolution=resolution, cluster=cluster)
    return solve_thermal(mesh, F, specs, ambient_temperature=ambient_temperature)
