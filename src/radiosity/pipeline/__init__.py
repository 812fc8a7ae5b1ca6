"""The stages composed: options, memory budget, the run and its result, the outputs.

:mod:`.options`
    :class:`~.options.Settings` and its option groups, frozen and checked
    together before any work.
:mod:`.budget`
    Memory estimates and the refusal of a run that cannot fit.
:mod:`.runner`
    :func:`~.runner.run`: mesh, form factors (or links), solve, refine,
    render; :class:`~.runner.Result`.
:mod:`.outputs`
    Files from a result: lit glTF/GLB, lightmaps, run statistics.
"""
