"""The import rules of docs/design.md ("Architecture"), checked in a fresh interpreter."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

CORE = ["eventkit", "eventkit.cli", "eventkit.perception", "eventkit.recording",
        "eventkit.importers", "eventkit.convert", "eventkit.info", "eventkit.benchmarks",
        "eventkit.framehough", "eventkit.headmotion", "eventkit.export"]
READERS = ["pipelines.replay", "pipelines.metrics", "pipelines.figures", "pipelines.rrd",
           "pipelines.batch", "pipelines.headmotion", "pipelines.pole_metrics"]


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
