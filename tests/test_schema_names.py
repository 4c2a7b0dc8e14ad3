"""Group and dataset names of the recording and replay files are spelled in one place.

:mod:`eventkit.io.schema` names every group (issue 22); everything that opens a file builds
its paths from those names. This test counts the names still spelled as string literals
elsewhere in the package folders, so that a new ``h5["ground_truth/t"]`` is caught.

What counts (a *group-name string*), docstrings excepted:

- a path of the recording's groups, relative as h5py takes it: a literal (or a constant part
  of an f-string) starting with ``ground_truth/``, ``online/``, ``robot/`` or ``scene/``;
- a path from the root as docs and messages show it, of any group of either file:
  ``/ground_truth``, ``/online/pole``, ``/pole``, ``/events/t`` ... (the whole literal: a
  sentence that mentions ``/scene`` is prose, not a path);
- a bare ``ground_truth``, ``online``, ``robot`` or ``scene`` where a file is opened by
  name: a positional argument of a call (``has_group(path, "ground_truth")``), a subscript
  (``h5["scene"]``), the left side of ``in`` (``"robot" in h5``) or a tuple element
  (``for group in ("robot", "ground_truth")``).

Not counted, as a literal cannot tell them from file I/O: bare replay group names
(``pole``, ``snn`` ... are also stage and configuration-section names: ``--stage pole``,
``configs["pole"]``), relative paths of ``events`` and of the replay groups (Rerun entity
paths such as ``events/image`` and ``snn/potential`` look the same), and bare names used as
dictionary keys or keyword values (metric columns such as ``scene``, figure metadata).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from eventkit.io import schema

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("eventkit", "recorders", "pipelines", "datasets")
SCHEMA = ROOT / "eventkit" / "io" / "schema.py"
LIMIT = 5
"""Strays allowed (issue 22's check): the few a literal count cannot tell from file I/O."""

RECORDING_GROUPS = (schema.GROUND_TRUTH, schema.ONLINE, schema.ROBOT, schema.SCENE)
ALL_GROUPS = (schema.EVENTS, *RECORDING_GROUPS, *schema.REPLAY_GROUPS, schema.LINES)
_RELATIVE = re.compile(rf"^({'|'.join(RECORDING_GROUPS)})/\S*$")
_ROOTED = re.compile(rf"^/({'|'.join(ALL_GROUPS)})(/\S*)?$")


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the string constants that are docstrings: a body's string statements (module,
    class and function docstrings, and the attribute docstrings after an assignment)."""
    out = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        for stmt in body if isinstance(body, list) else ():
            if (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant)
                    and isinstance(stmt.value.value, str)):
                out.add(id(stmt.value))
    return out


def _io_positions(tree: ast.AST) -> set[int]:
    """ids of the nodes in a position where a file's group is named: positional call
    arguments, subscripts, the left side of ``in``/``not in``, tuple elements."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            out |= {id(arg) for arg in node.args}
        elif isinstance(node, ast.Subscript):
            out.add(id(node.slice))
        elif isinstance(node, ast.Compare) and isinstance(node.ops[0], ast.In | ast.NotIn):
            out.add(id(node.left))
        elif isinstance(node, ast.Tuple):
            out |= {id(elt) for elt in node.elts}
    return out


def group_name_strings(source: str) -> list[tuple[int, str]]:
    """``(line, literal)`` of every group-name string of ``source`` (see the module)."""
    tree = ast.parse(source)
    skip, io = _docstrings(tree), _io_positions(tree)
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Constant) or not isinstance(node.value, str):
            continue
        if id(node) in skip:
            continue
        text = node.value
        bare = text in RECORDING_GROUPS and id(node) in io
        if bare or _RELATIVE.match(text) or _ROOTED.match(text):
            found.append((node.lineno, node.col_offset, text))
    return [(line, text) for line, _, text in sorted(found)]


def test_the_counter_sees_what_it_should():
    code = '''
"""Docstring: h5["ground_truth/t"] is not counted."""
a = h5["ground_truth/t"]
b = "robot" in h5
c = has_group(path, "scene")
d = f"online/{stage}"
e = "/pole"
f = {"scene": 1, "online": 2}
g = configs["pole"], "events/image", "snn/potential"
h = f"{path}: /scene: the file stores no scene"
i = (("robot", x), ("ground_truth", y))
'''
    assert [text for _, text in group_name_strings(code)] == [
        "ground_truth/t", "robot", "scene", "online/", "/pole", "robot", "ground_truth"]


def _strays() -> list[str]:
    out = []
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path == SCHEMA:
                continue
            rel = path.relative_to(ROOT).as_posix()
            out += [f"{rel}:{line}: {text!r}"
                    for line, text in group_name_strings(path.read_text())]
    return out


def test_group_names_are_spelled_in_the_schema_module():
    strays = _strays()
    assert len(strays) <= LIMIT, (
        f"{len(strays)} group-name strings outside eventkit/io/schema.py (at most {LIMIT}); "
        "use its constants (GROUND_TRUTH, online(stage), h5path(...)):\n" + "\n".join(strays))
