"""Applications composed of the pipeline's stages.

:mod:`.relighting`
    One solve per light group at unit strength (a basis), mixed afterwards.
:mod:`.design`, :mod:`.design_solve`
    The light group strengths that meet target light levels best.
:mod:`.thermal`
    Net radiative heat exchange between grey diffuse surfaces.
:mod:`.photometry`
    Lux and cd/m^2: a work plane's illuminance, per-surface figures.
:mod:`.batch`
    Many runs from one TOML jobs file.
"""
