"""Scenes from files: ``eventkit record --scene FILE.json`` and ``--scene REC.h5``.

The format is docs/simulator.md, "Scene files"; the loader is :mod:`eventkit.scene.file`.
"""

from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import h5py  # noqa: E402
import pytest  # noqa: E402

from eventkit.errors import ConfigError  # noqa: E402
from eventkit.scene.file import load_scene  # noqa: E402
from eventkit.scene.generate import make_scene  # noqa: E402
from eventkit.scene.model import Floor, Lighting, Pole, Room, Scene  # noqa: E402


def _write(path, data) -> str:
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(path)


def test_to_json_file_load_round_trip(tmp_path):
    for scene in (make_scene("paper-case1"), make_scene("random", 4), make_scene("clutter", 5)):
        path = _write(tmp_path / "s.json", scene.to_json())
        assert load_scene(path) == scene  # the name stored in the file wins over the stem


def test_a_partial_file_takes_the_defaults(tmp_path):
    path = _write(tmp_path / "corner.json", {"pole": {"x": 0.3, "y": 1.8}})
    scene = load_scene(path)
    assert scene == Scene(name="corner", pole=Pole(x=0.3, y=1.8))
    assert scene.floor == Floor() and scene.room == Room() and scene.lighting == Lighting()
    assert scene.distractors == () and scene.lookalikes == () and scene.seed is None
    # nested defaults: a room with only its wall colour keeps the default walls' positions
    path = _write(tmp_path / "grey.json", {"name": "g", "pole": {"x": 0.0, "y": 2.0, "radius": 1},
                                          "room": {"wall_rgb": [0.4, 0.4, 0.4]},
                                          "lookalikes": [{"x": 1.0, "y": 2.5}]})
    scene = load_scene(path)
    assert scene.room == Room(wall_rgb=(0.4, 0.4, 0.4)) and scene.name == "g"
    assert scene.pole.radius == 1.0 and isinstance(scene.pole.radius, float)
    assert scene.lookalikes == (Pole(x=1.0, y=2.5),)


def test_static_scenes_keep_the_json_of_the_first_format():
    """A pole's velocity and the look-alikes are left out at their defaults, so a static
    scene's JSON is what eventkit wrote before they existed (readers of old versions)."""
    d = json.loads(make_scene("paper-case2").to_json())
    assert "lookalikes" not in d and "velocity_mps" not in d["pole"]
    moving = Scene(name="m", pole=Pole(x=0.0, y=1.0, velocity_mps=(0.01, 0.0)),
                   lookalikes=(Pole(x=1.5, y=1.0),))
    d = json.loads(moving.to_json())
    assert d["pole"]["velocity_mps"] == [0.01, 0.0] and "velocity_mps" not in d["lookalikes"][0]
    assert Scene.from_json(moving.to_json()) == moving


def test_the_record_config_says_which_file(tmp_path):
    from recorders.loop import RecordConfig, resolve_configs

    path = _write(tmp_path / "mine.json", {"pole": {"x": -0.3, "y": 2.0}})
    configs = resolve_configs(RecordConfig(scene=path))
    assert configs["record"].scene == path
    from eventkit.config import to_jsonable

    assert to_jsonable(configs)["record"]["scene"] == path


def _h5_without_scene(path) -> str:
    with h5py.File(path, "w") as h5:
        h5["events/t"] = [0, 1]
    return str(path)


BAD = {
    "missing.json": (None, "missing.json: --scene: no such file"),
    "text.json": ("pole: here", "text.json: --scene: not JSON (line 1, column 1"),
    "empty.json": ("", "empty.json: --scene: not JSON"),
    "list.json": ([1, 2], "list.json: scene: expected an object"),
    "top.json": ({"pole": {"x": 0, "y": 1}, "colour": 1}, "top.json: colour: unknown field"),
    "typo.json": ({"pole": {"x": 0, "y": 1, "radus": 0.1}},
                  "typo.json: pole.radus: unknown field (did you mean radius?)"),
    "deep.json": ({"pole": {"x": 0, "y": 1}, "lookalikes": [{"x": 1, "y": 2, "hieght": 2}]},
                  "deep.json: lookalikes[0].hieght: unknown field (did you mean height?)"),
    "string.json": ({"pole": {"x": 0, "y": "1.5"}},
                    "string.json: pole.y: expected a number, got the string '1.5'"),
    "bool.json": ({"pole": {"x": True, "y": 1}}, "bool.json: pole.x: expected a number"),
    "rgb.json": ({"pole": {"x": 0, "y": 1, "rgb": [0.1, 0.1]}},
                 "rgb.json: pole.rgb: expected a list of 3 numbers"),
    "negative.json": ({"pole": {"x": 0, "y": 1, "radius": -0.05}},
                      "negative.json: pole.radius: must be > 0, got -0.05"),
    "floor.json": ({"pole": {"x": 0, "y": 1}, "floor": {"kind": "marble"}},
                   "floor.json: floor.kind: the string 'marble': expected one of plain"),
    "outside.json": ({"pole": {"x": 7, "y": 1}}, "outside.json: pole.x: 7.0 is outside the room"),
    "nopole.json": ({"name": "x"}, "nopole.json: pole: missing: it has no default"),
    "noy.json": ({"pole": {"x": 0}}, "noy.json: pole.y: missing"),
    "velocity.json": ({"pole": {"x": 0, "y": 1, "velocity_mps": [0.01]}},
                      "velocity.json: pole.velocity_mps: expected a list of 2 numbers"),
    "nan.json": ('{"pole": {"x": NaN, "y": 1}}', "nan.json: pole.x: must be a finite number"),
    "room.json": ({"pole": {"x": 0, "y": 1}, "room": {"y_min": -1}},
                  "room.json: room.y_min: -1.0 cuts through the robot's body"),
    "noscene.h5": ("h5", "noscene.h5: /scene: the file stores no scene"),
    "broken.h5": ("not hdf5 at all", "broken.h5: --scene: HDF5 cannot read it"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_a_bad_scene_file_is_one_line_exit_2_and_nothing_written(name, tmp_path, run_cli):
    content, expected = BAD[name]
    path = tmp_path / name
    if content == "h5":
        _h5_without_scene(path)
    elif content is not None:
        _write(path, content)
    out = tmp_path / "out.h5"
    status, stdout, stderr = run_cli("record", "--scene", path, "--duration", "1", "--out", out)
    assert status == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"eventkit: error: {tmp_path}/{expected}"), lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({name} - {"missing.json"})


def test_a_typo_in_a_builtin_name_says_what_is_allowed(tmp_path, run_cli):
    status, _, stderr = run_cli("record", "--scene", "paper-case3", "--out", tmp_path / "o.h5")
    assert status == 2
    assert stderr.startswith("eventkit: error: paper-case3: --scene: no such file; give a "
                             "built-in scene (paper-case1, paper-case2, random, clutter)")
    with pytest.raises(ConfigError, match="--scene: is a folder"):
        load_scene(tmp_path)


# --- recording from a file, then from the recording ------------------------------------------

MINE = {"pole": {"x": -0.3, "y": 2.0, "radius": 0.06},
        "lookalikes": [{"x": 1.5, "y": 2.0, "rgb": [0.95, 0.95, 0.95]}]}


@pytest.fixture(scope="module")
def file_recording(tmp_path_factory):
    """A 0.2 s recording of a scene file (``mine.json``), made through the CLI."""
    from eventkit.cli import main

    folder = tmp_path_factory.mktemp("scenefile")
    scene = _write(folder / "mine.json", MINE)
    out = folder / "mine.h5"
    assert main(["record", "--scene", scene, "--duration", "0.2", "--out", str(out)]) == 0
    return scene, out


def test_recording_a_scene_file_stores_it_and_says_which(file_recording):
    from eventkit.io.recording import Recording

    scene_path, out = file_recording
    with Recording(out) as rec:
        assert rec.config["record"]["scene"] == scene_path
        attrs = rec.h5["scene"].attrs
        assert attrs["name"] == scene_path
        stored = Scene.from_json(attrs["scene"])
        assert stored == load_scene(scene_path) and stored.name == "mine"
        assert stored.lookalikes == (Pole(x=1.5, y=2.0, rgb=(0.95, 0.95, 0.95)),)


def test_a_recording_given_as_scene_reuses_its_scene(file_recording, tmp_path, run_cli):
    from eventkit.io.recording import Recording

    _, first = file_recording
    out = tmp_path / "again.h5"
    status, _, stderr = run_cli("record", "--scene", first, "--duration", "0.2", "--out", out)
    assert status == 0, stderr
    with Recording(first) as a, Recording(out) as b:
        assert b.h5["scene"].attrs["scene"] == a.h5["scene"].attrs["scene"]
        assert b.h5["scene"].attrs["name"] == str(first)
        assert b.config["record"]["scene"] == str(first)


APPROACH = {"name": "approach", "pole": {"x": 0.05, "y": 0.4, "velocity_mps": [0.0, -0.6]}}
"""A pole 1.3 m ahead coming toward the robot at 0.6 m/s: it is reached in about 1.7 s,
where a pole standing still there would be 1.2 m away."""


def test_a_moving_pole_is_reached_where_it_is(tmp_path, run_cli):
    import numpy as np

    from eventkit.io.recording import Recording

    scene, out = _write(tmp_path / "approach.json", APPROACH), tmp_path / "approach.h5"
    status, stdout, stderr = run_cli("record", "--scene", scene, "--duration", "3", "--out", out)
    assert status == 0, stderr
    assert stdout.strip().splitlines()[-1].startswith("reached at t=")
    with Recording(out) as rec:
        assert rec.h5.attrs["outcome"] == "reached"
        truth = rec.read_group("ground_truth")
    t = truth["t"] * 1e-6
    cam = truth["camera_pos"]
    # the distance to the pole where it is at each moment, by hand from the camera's position
    expected = np.hypot(0.05 - cam[:, 0], 0.4 - 0.6 * t - cam[:, 1])
    np.testing.assert_allclose(truth["pole_distance"], expected, rtol=0, atol=1e-12)
    assert truth["pole_distance"][-1] <= 0.25 and 1.3 < t[-1] < 2.3
    assert np.hypot(0.05 - cam[-1, 0], 0.4 - cam[-1, 1]) > 1.0  # a static pole: far away


def test_the_examples_in_the_docs_are_valid_scene_files(tmp_path):
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "simulator.md").read_text()
    blocks = re.findall(r"```json\n(.*?)```", doc, flags=re.S)
    assert len(blocks) >= 2
    for i, text in enumerate(blocks):
        scene = load_scene(_write(tmp_path / f"example{i}.json", text))
        assert scene.name in (f"example{i}", json.loads(text).get("name"))
    assert scene.pole.moving and scene.lookalikes and scene.floor.kind == "checker"
