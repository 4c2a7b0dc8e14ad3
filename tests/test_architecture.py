"""The import rules of docs/design.md ("Architecture"), checked in a fresh interpreter."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

CORE = sorted(["eventkit", "eventkit.cli"] + [
    ".".join(p.relative_to(Path(__file__).resolve().parents[1]).with_suffix("").parts)
    for p in (Path(__file__).resolve().parents[1] / "eventkit").rglob("*.py")
    if p.name not in ("__init__.py", "__main__.py")])
"""Every module of the core."""
READERS = ["pipelines.replay", "pipelines.metrics", "pipelines.figures", "pipelines.rrd",
           "pipelines.batch", "pipelines.headmotion", "pipelines.pole_metrics",
           "pipelines.pole_comparison"]


def _loaded_after_importing(modules: list[str]) -> list[str]:
    code = textwrap.dedent(f"""
        import importlib, json, sys
        for name in {modules!r}:
            importlib.import_module(name)
        print(json.dumps(sorted(sys.modules)))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_core_imports_neither_the_simulator_nor_the_pipelines():
    loaded = _loaded_after_importing(CORE)
    assert "mujoco" not in loaded
    assert not [m for m in loaded if m.split(".")[0] in ("recorders", "pipelines", "datasets")]


def test_replay_metrics_and_figures_never_load_the_simulator():
    loaded = _loaded_after_importing(READERS)
    assert "mujoco" not in loaded
    assert not [m for m in loaded if m.split(".")[0] == "recorders"]


# --- the same rules, read from the source: every import statement, function-local ones too

ROOT = Path(__file__).resolve().parents[1]

CLI_MAY_IMPORT = {"eventkit/cli.py"}
"""The one module of the core that imports the packages above it (docs/design.md)."""

PIPELINES_MAY_RECORD = {"pipelines/demo.py", "pipelines/bench.py"}
"""The pipelines that make data with the simulator (the demo, the replay benchmark)."""


def _imported_packages(path: Path) -> set[str]:
    """Top-level packages that ``path`` imports anywhere: ``import x``, ``from x import y``
    and ``importlib.import_module("x...")`` / ``__import__("x...")`` with a literal name."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name) and node.func.id == "__import__"))):
            found.add(node.args[0].value.split(".")[0])
    return found


def _sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _offenders(package: str, forbidden: set[str], allowed: set[str]) -> dict[str, set[str]]:
    out = {}
    for path in _sources(package):
        name = path.relative_to(ROOT).as_posix()
        bad = _imported_packages(path) & forbidden
        if bad and name not in allowed:
            out[name] = bad
    return out


def test_the_checker_sees_function_local_imports(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("import os\n\ndef f():\n    from recorders import dvs\n"
                   "    import pipelines.bench\n    importlib.import_module('datasets.suites')\n")
    assert _imported_packages(src) == {"os", "recorders", "pipelines", "datasets"}


def test_no_core_module_but_the_cli_imports_the_packages_above_it():
    assert _sources("eventkit")
    assert _offenders("eventkit", {"recorders", "pipelines", "datasets"}, CLI_MAY_IMPORT) == {}


def test_only_the_demo_and_the_replay_benchmark_import_the_simulator():
    assert _offenders("pipelines", {"recorders", "mujoco"}, PIPELINES_MAY_RECORD) == {}


def test_the_simulator_never_imports_the_pipelines():
    assert _offenders("recorders", {"pipelines", "datasets"}, set()) == {}


# --- no circle of imports, counting every import statement (type-checking ones included)

PACKAGES = ("eventkit", "recorders", "pipelines", "datasets")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_modules(path: Path, known: set[str]) -> set[str]:
    """The project's modules that ``path`` imports anywhere (``from a.b import c`` counts
    ``a.b.c`` when that is a module, else ``a.b``)."""
    here = _module_name(path)
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module is not None:
            base = node.module
            if node.level:
                pkg = here.split(".")[:len(here.split(".")) - node.level
                                      + (path.name == "__init__.py")]
                base = ".".join([*pkg, node.module])
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                     for a in node.names]
        else:
            continue
        found |= {n for n in names if n in known and n != here}
    return found


def _graph() -> dict[str, set[str]]:
    paths = [p for pkg in PACKAGES for p in _sources(pkg)]
    known = {_module_name(p) for p in paths}
    return {_module_name(p): _imported_modules(p, known) for p in paths}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_circle_finder_finds_a_circle():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_circle_of_imports():
    graph = _graph()
    assert "eventkit.perception.pole.config" in graph["eventkit.perception.pole.detector"]
    assert _circles(graph) == []


def test_the_public_names_are_importable_from_eventkit_and_listed():
    code = textwrap.dedent("""
        import json, sys
        import eventkit
        before = sorted(m for m in sys.modules if m.startswith("eventkit.perception"))
        missing = [n for n in eventkit.__all__ if getattr(eventkit, n, None) is None]
        print(json.dumps([before, missing, sorted(eventkit.__all__)]))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    before, missing, listed = json.loads(out.stdout.strip().splitlines()[-1])
    assert before == []  # the stages load on first use, not with ``import eventkit``
    assert missing == []
    for name in ("open_recording", "HoughSNN", "PoleDetector", "PoleConfig", "SNNConfig",
                 "DepthConfig", "ControlConfig", "Perception", "Camera", "EventkitError"):
        assert name in listed


# --- the tree: a short top level, subpackages by concept, small files, the layers

def _subpackage(module: str) -> str:
    """``eventkit.io.h5in`` -> ``io``; a top-level module -> ``top``."""
    parts = module.split(".")
    if len(parts) > 2 or (len(parts) == 2 and (ROOT / "eventkit" / parts[1]).is_dir()):
        return parts[1]
    return "top"


def test_a_short_top_level_and_subpackages_by_concept():
    top = sorted(p.name for p in (ROOT / "eventkit").glob("*.py"))
    subpackages = sorted(p.name for p in (ROOT / "eventkit").iterdir()
                         if (p / "__init__.py").is_file())
    assert len(top) <= 12, top
    assert {"io", "perception", "scene"} <= set(subpackages), subpackages


def test_no_file_over_600_lines():
    long = {p.relative_to(ROOT).as_posix(): n for pkg in PACKAGES for p in _sources(pkg)
            if (n := len(p.read_text().splitlines())) > 600}
    assert long == {}


def test_kernels_import_nothing_from_their_wrappers():
    graph = _graph()
    kernels = [m for m in graph if m.startswith("eventkit.")
               and (m.rsplit(".", 1)[1].startswith("_") and "kernel" in m
                    or m.endswith("._linalg"))]
    assert len(kernels) >= 6, kernels
    for k in kernels:
        wrappers = {m for m in graph[k] if "kernel" not in m and not m.endswith("._linalg")}
        assert wrappers == set(), (k, wrappers)


LAYERS = {"top": {"top"}, "io": {"top", "io"}, "scene": {"top", "io", "scene"},
          "perception": {"top", "io", "perception"}, "benchmarks": {"top", "io", "perception"}}
"""Which parts of the core each part may import (docs/design.md, "Architecture"): files
below the stages, scenes beside them; the CLI (at the top) hands commands on and is left out."""


def test_the_core_layers_import_downwards_only():
    graph = _graph()
    bad = {}
    for module, imported in graph.items():
        if not module.startswith("eventkit") or module in ("eventkit", "eventkit.cli"):
            continue
        part = _subpackage(module)
        wrong = {m for m in imported if m.startswith("eventkit")
                 and m != "eventkit" and _subpackage(m) not in LAYERS[part] | {part}}
        if wrong:
            bad[module] = sorted(wrong)
    assert bad == {}
