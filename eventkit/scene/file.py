"""What ``eventkit record --scene`` names: a built-in scene, a scene file or a recording.

:func:`load_scene` turns the argument into a :class:`~eventkit.scene.model.Scene`:

- a built-in name (:data:`eventkit.scene.generate.SCENE_NAMES`):
:func:`~eventkit.scene.generate.make_scene`
  with the recording's seed;
- ``FILE.json``: the JSON of :meth:`Scene.to_json` (a recording's ``/scene`` attribute
  ``scene``), fields left out taking their defaults and ``name`` the file's stem;
- ``REC.h5`` (or ``.hdf5``): the scene a recording stores in ``/scene``.

Every problem is one :class:`~eventkit.errors.ConfigError` line,
``"<file>: <field>: <what is wrong, what to do>"``, raised before anything is simulated.
The format is described in docs/simulator.md, "Scene files".
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from eventkit.errors import ConfigError, EventkitError
from eventkit.io.schema import SCENE, SCENE_ATTR, rooted
from eventkit.scene.generate import SCENE_NAMES, make_scene
from eventkit.scene.model import DOCS, Scene

RECORDING_SUFFIXES = (".h5", ".hdf5")
"""Suffixes of a recording whose stored scene is reused."""

MAX_SCENE_BYTES = 1 << 20
"""Largest scene file or ``/scene`` attribute read, bytes (a scene is a few kB)."""

_WHAT = (f"give a built-in scene ({', '.join(SCENE_NAMES)}), a scene file .json or a "
         "recording .h5")


def is_builtin(spec: str) -> bool:
    """Whether ``spec`` names a built-in scene (rather than a file)."""
    return spec in SCENE_NAMES


def load_scene(spec: str | os.PathLike, seed: int | None = None) -> Scene:
    """The scene ``spec`` names (see the module's docstring).

    Parameters
    ----------
    spec : str or path
        A built-in name, a ``.json`` scene file or a recording (``.h5``).
    seed : int, optional
        The seed of a built-in ``random`` or ``clutter`` scene (files ignore it).

    Raises
    ------
    ConfigError
        The file is missing, unreadable, not JSON, not a scene, or a field is wrong.

    Examples
    --------
    >>> load_scene("paper-case2").pole.x
    0.574
    >>> load_scene("no-such-scene.json")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    eventkit.errors.ConfigError: no-such-scene.json: --scene: no such file; give a built-in ...
    """
    text = os.fspath(spec)
    if is_builtin(text):
        return make_scene(text, rng=seed)
    path = Path(text)
    if not path.is_file():
        why = "is a folder, not a file" if path.is_dir() else "no such file"
        raise ConfigError(f"{text}: --scene: {why}; {_WHAT}")
    if path.suffix.lower() in RECORDING_SUFFIXES:
        return _from_recording(text)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_SCENE_BYTES + 1)
    except OSError as e:
        raise ConfigError(f"{text}: --scene: cannot read it ({e.strerror}); {_WHAT}") from e
    if len(raw) > MAX_SCENE_BYTES:
        raise ConfigError(f"{text}: --scene: larger than {MAX_SCENE_BYTES} bytes, not a scene "
                          f"file; {_WHAT}")
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ConfigError(f"{text}: --scene: not a text file (not UTF-8); a scene file is "
                          f"JSON ({DOCS})") from e
    except json.JSONDecodeError as e:
        raise ConfigError(f"{text}: --scene: not JSON (line {e.lineno}, column {e.colno}: "
                          f"{e.msg}); a scene file is JSON ({DOCS})") from e
    if isinstance(data, dict) and "name" not in data:
        data = {**data, "name": path.stem}
    return Scene.from_dict(data, source=text)


def _from_recording(text: str) -> Scene:
    """The scene stored in a recording's ``/scene`` (attribute ``scene``)."""
    from eventkit.io.h5in import open_h5  # h5py: only when a recording is given

    try:
        h5 = open_h5(text)
    except EventkitError as e:
        raise ConfigError(f"{text}: --scene: HDF5 cannot read it as a recording; give a "
                          "recording made by eventkit record, or a scene file .json") from e
    with h5:
        attrs = getattr(h5.get(SCENE), "attrs", {})
        if SCENE_ATTR not in attrs:
            raise ConfigError(f"{text}: /scene: the file stores no scene (no /scene group "
                              "with a 'scene' attribute: not a simulated recording); give a "
                              "recording made by eventkit record, or a scene file .json")
        value = attrs[SCENE_ATTR]
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if not isinstance(value, str) or len(value) > MAX_SCENE_BYTES:
        raise ConfigError(f"{text}: /scene: its 'scene' attribute is not a JSON text; the "
                          "recording is damaged, give another")
    try:
        data = json.loads(value)
    except json.JSONDecodeError as e:
        raise ConfigError(f"{text}: /scene: its 'scene' attribute is not JSON ({e.msg}); the "
                          "recording is damaged, give another") from e
    return Scene.from_dict(data, source=f"{text}: {rooted(SCENE)}")
