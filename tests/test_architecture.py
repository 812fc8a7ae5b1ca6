"""The package's rooms follow the pipeline: imports run from later stages to earlier ones only.

Every import counts, function-local ones included (a lazy import hides a cycle
from Python, not from a reader). The top-level ``radiosity/__init__.py`` is the
public API and may name any stage; it is not a room.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "radiosity"

# The layers, first to last. A room may import rooms above it, never below.
LAYERS = {
    "infrastructure": ["errors", "jit", "geometry"],
    "model": ["lights", "scene"],
    "input": ["io"],
    "stages": ["rays", "meshing", "formfactors", "solvers", "refine", "shading", "raster"],
    "orchestration": ["pipeline"],
    "applications": ["studies"],
    "front ends": ["viewer", "cli", "__main__"],
}
ORDER = [room for rooms in LAYERS.values() for room in rooms]


def _room(dotted: str) -> str | None:
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "radiosity" else None


def _imports(path: Path, module: str):
    """(line, imported dotted name) of every import in a file, relative ones resolved."""
    here = module.split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[:len(package) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            yield node.lineno, base
            for alias in node.names:
                yield node.lineno, f"{base}.{alias.name}"


def _edges():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        module = ".".join(rel.parts)
        if module.endswith(".__init__"):
            module = module[:-len(".__init__")]
        src = _room(module)
        if src is None:
            continue
        for line, target in _imports(path, module):
            dst = _room(target)
            if dst is None or dst == src:
                continue
            if (PACKAGE / dst).is_dir() or (PACKAGE / f"{dst}.py").exists():
                yield src, dst, f"{path.relative_to(PACKAGE)}:{line}"


def test_every_room_has_a_place_in_the_pipeline():
    rooms = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    rooms |= {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert rooms - set(ORDER) == set()


def test_no_import_runs_from_an_earlier_stage_to_a_later_one():
    rank = {name: i for i, name in enumerate(ORDER)}
    back = [f"{where}: {src} imports {dst}" for src, dst, where in _edges()
            if rank[dst] > rank[src]]
    assert back == []


def test_no_package_cycle():
    graph: dict[str, set[str]] = {}
    for src, dst, _ in _edges():
        graph.setdefault(src, set()).add(dst)

    def reaches(a, b, seen=()):
        return any(n == b or (n not in seen and reaches(n, b, seen + (n,)))
                   for n in graph.get(a, ()))

    cycles = sorted(r for r in graph if reaches(r, r))
    assert cycles == []


def test_the_readme_table_lists_the_layers_in_order():
    text = (PACKAGE.parents[1] / "README.md").read_text(encoding="utf-8")
    section = text.split("## How it works", 1)[1].split("\n## ", 1)[0]
    rows = [line.split("|")[1:3] for line in section.splitlines() if line.startswith("| ") and "`radiosity." in line]
    table = [(layer.strip(), room.strip().strip("`").removeprefix("radiosity.")) for layer, room in rows]
    assert table == [(layer, room) for layer, rooms in LAYERS.items() for room in rooms if room != "__main__"]


def test_import_is_light():
    """``import radiosity`` loads no stage (and so neither numpy nor numba)."""
    code = ("import sys, radiosity; "
            "print(sorted(m for m in sys.modules if m.startswith(('radiosity.', 'numpy', 'numba'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("verb, module", [
    ("load", "radiosity.io"), ("mesh", "radiosity.meshing"),
    ("form_factors", "radiosity.formfactors"), ("solve", "radiosity.solvers"),
    ("run", "radiosity.pipeline.runner"), ("render", "radiosity.pipeline.runner"),
    ("export", "radiosity.pipeline.outputs"), ("write_image", "radiosity.raster.image"),
    ("relight", "radiosity.studies.relighting"), ("solve_basis", "radiosity.studies.relighting"),
    ("design", "radiosity.studies.design"), ("work_plane", "radiosity.studies.photometry"),
    ("thermal", "radiosity.studies.thermal"),
])
def test_verbs_are_functions_that_importing_a_subpackage_cannot_rebind(verb, module):
    import importlib

    import radiosity
    importlib.import_module(module)
    for sub in ("io", "meshing", "formfactors", "solvers", "refine", "shading", "raster",
                "pipeline.runner", "pipeline.outputs", "studies.relighting", "studies.photometry",
                "studies.design", "studies.thermal"):
        importlib.import_module(f"radiosity.{sub}")
    value = getattr(radiosity, verb)
    assert callable(value) and not isinstance(value, type(radiosity))
    assert value.__module__.startswith(module)
