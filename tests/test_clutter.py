"""Clutter scenes: look-alike poles, the placement rule, a moving target, the clutter-20 suite.

The rule is checked here from the scene's numbers alone (bearings and distances computed
again, not by the generator's own checker), on 200 seeds.
"""

from __future__ import annotations

import hashlib
import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eventkit.scene.clutter import start_bearing_deg  # noqa: E402
from eventkit.scene.generate import make_scene  # noqa: E402
from eventkit.scene.model import START_XY, Scene  # noqa: E402

SEEDS = range(200)
HORIZON_S = 150.0


@pytest.fixture(scope="module")
def scenes():
    return {s: make_scene("clutter", s) for s in SEEDS}


def _bearing(x, y) -> np.ndarray:
    """|bearing| from the start pose (heading +y), deg."""
    return np.abs(np.degrees(np.arctan2(np.asarray(x) - START_XY[0],
                                        np.asarray(y) - START_XY[1])))


def _samples(pole, n: int = 301) -> np.ndarray:
    """(n, 2) positions of a pole over the horizon."""
    t = np.linspace(0.0, HORIZON_S, n)
    vx, vy = pole.velocity_mps
    return np.stack([pole.x + vx * t, pole.y + vy * t], axis=1)


def _to_segment(points: np.ndarray, a, b) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)


def test_random_scenes_are_those_of_the_first_version():
    """Hashes of ``make_scene("random", s).to_json()`` computed with the code before clutter
    scenes existed (commit 9dc52b3): random-20's scenes must not change."""
    expected = {0: "6ed087d0334cabba74168a8a7a7d25acf473d764eb0e329c5d17e8d976a0a3e8",
                1: "1d5ff30795da919ce6c972a96e5942e141cd7e770f9b5f1cf4513b6c69ac7a6d",
                7: "07ee475fe203bd250538a112f94ab7336e1f15c9f63b6fc28a8b8af1715a9007",
                13: "9b4e372051e172529c5a917ce4f4fb43cad73da5e030fdcde73b884b1a2149ad",
                42: "7d3ff93abfe71086bb7e0c678f35bd27dc75e1a7072f82b7a4e73c9643bea9e4"}
    for seed, digest in expected.items():
        assert hashlib.sha256(make_scene("random", seed).to_json().encode()).hexdigest() == digest
    h = hashlib.sha256()
    for seed in range(20):
        h.update(make_scene("random", seed).to_json().encode() + b"\n")
    assert h.hexdigest() == "f2a5a6d7da2cc6eef9014e03cc5ac79f9ffe9cdecd6685052b85cbf5f9f3a5be"
    assert hashlib.sha256(make_scene("paper-case2").to_json().encode()).hexdigest() == (
        "5b53cb33274ee957508090d0d5fbc09f6ecde5baebf77d139459243ea9161ded")


def test_same_seed_same_scene_and_clutter_extends_random(scenes):
    assert make_scene("clutter", 11) == scenes[11] and scenes[11] != scenes[12]
    assert scenes[11].seed == 11 and scenes[11].name == "clutter"
    for s in range(30):
        c, r = scenes[s], make_scene("random", s)
        assert (c.floor, c.room, c.lighting) == (r.floor, r.room, r.lighting)
        # the random scene's distractors, less the pole-like cylinders that break the
        # placement rule (random-001's at -18 deg)
        kept = [d for d in r.distractors if d in c.distractors]
        assert list(c.distractors) == kept
        for d in set(r.distractors) - set(c.distractors):
            assert d.kind == "cylinder" and 2 * d.size[2] >= 1.0
            tb = abs(start_bearing_deg(r.pole.x, r.pole.y))
            assert abs(start_bearing_deg(d.x, d.y)) < tb + 10
        assert (c.pole.x, c.pole.y, c.pole.radius, c.pole.height, c.pole.rgb) == (
            r.pole.x, r.pole.y, r.pole.radius, r.pole.height, r.pole.rgb)
        assert Scene.from_json(c.to_json()) == c


def test_look_alikes_are_of_the_target_class(scenes):
    counts = [len(s.lookalikes) for s in scenes.values()]
    assert min(counts) >= 1 and max(counts) <= 3 and {1, 2, 3} <= set(counts)
    for s in scenes.values():
        for la in s.lookalikes:
            assert 0.7 * s.pole.radius - 1e-12 <= la.radius <= 1.3 * s.pole.radius + 1e-12
            assert 1.5 <= la.height <= 3.0
            g = la.rgb[0]
            assert la.rgb == (g, g, g) and (0.05 <= g <= 0.25 or 0.9 <= g <= 1.0)
    greys = [la.rgb[0] for s in scenes.values() for la in s.lookalikes]
    assert min(greys) < 0.25 and max(greys) > 0.9  # both classes occur


def test_the_placement_rule_holds_on_200_seeds(scenes):
    classes = {"beside": 0, "behind": 0, "late": 0}
    for seed, s in scenes.items():
        t = s.pole
        tb = float(_bearing(t.x, t.y))
        start, target = np.array(START_XY), np.array([t.x, t.y])
        u = (target - start) / np.linalg.norm(target - start)
        body = (START_XY, (START_XY[0], START_XY[1] - 1.3))
        others_all = [(d.x, d.y, d.footprint_m) for d in s.distractors]
        for i, la in enumerate(s.lookalikes):
            where = f"seed {seed}, look-alike {i}"
            b0 = float(_bearing(la.x, la.y))
            # the target is the pole-like object nearest the view's centre at the start
            assert b0 >= tb + 10.0 - 1e-9 or b0 > 40.0, where
            path = _samples(la)
            past = (np.array([la.x, la.y]) - target) @ u
            if la.moving:
                classes["late"] += 1
                speed = math.hypot(*la.velocity_mps)
                assert 0.02 <= speed <= 0.05 and b0 > 45.0, where
                inside = np.flatnonzero(_bearing(*_samples(la, 15001).T) <= 32.5)
                assert inside.size and 20.0 <= inside[0] * 0.01 <= 80.0, where
            else:
                off = np.linalg.norm(np.array([la.x, la.y]) - (target + past * u))
                behind = 0.5 - 1e-9 <= past <= 2.0 + 1e-9 and 0.15 - 1e-9 <= off <= 0.6 + 1e-9
                beside = (0.5 - 1e-9 <= abs(la.x - t.x) <= 1.2 + 1e-9
                          and abs(la.y - t.y) <= 0.5 + 1e-9)
                assert behind or beside, where
                classes["behind" if behind else "beside"] += 1
            # off the line start → target (behind ones lie on its far side, past the target)
            assert _to_segment(path, start, target).min() >= 0.5 - 1e-6, where
            assert _to_segment(path, *body).min() - la.radius >= 0.6 - 1e-6, where
            r = s.room
            m = la.radius + 0.3
            assert (path[:, 0] > r.x_min + m).all() and (path[:, 0] < r.x_max - m).all(), where
            assert (path[:, 1] > r.y_min + m).all() and (path[:, 1] < r.y_max - m).all(), where
            gaps = [np.linalg.norm(path - (x, y), axis=1).min() - la.radius - fr
                    for x, y, fr in others_all]
            gaps += [np.linalg.norm(path - _samples(t), axis=1).min() - la.radius - t.radius]
            gaps += [np.linalg.norm(path - _samples(o), axis=1).min() - la.radius - o.radius
                     for j, o in enumerate(s.lookalikes) if j != i]
            assert min(gaps) >= 0.4 - 1e-6, where
    assert min(classes.values()) >= 20, classes  # every class occurs


def test_a_third_of_the_targets_move_and_keep_clear(scenes):
    moving = [s for s in scenes.values() if s.pole.moving]
    assert 0.2 <= len(moving) / len(scenes) <= 0.4
    for s in moving:
        t = s.pole
        assert 0.005 <= math.hypot(*t.velocity_mps) <= 0.015
        path = _samples(t)
        r, m = s.room, t.radius + 0.3
        assert (path[:, 0] > r.x_min + m).all() and (path[:, 0] < r.x_max - m).all()
        assert (path[:, 1] > r.y_min + m).all() and (path[:, 1] < r.y_max - m).all()
        for d in s.distractors:
            gap = np.linalg.norm(path - (d.x, d.y), axis=1).min() - t.radius - d.footprint_m
            assert gap >= 0.4 - 1e-6
        assert np.linalg.norm(path - START_XY, axis=1).min() >= 0.6


def test_clutter_scenes_build_with_look_alikes_and_movers():
    from recorders.physics import SnakeSim

    for seed in range(6):
        s = make_scene("clutter", seed)
        sim = SnakeSim(s)
        m = sim.model
        assert m.nmocap == sum(p.moving for p in s.poles())
        for i in range(len(s.lookalikes)):
            import mujoco

            assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"lookalike{i}") >= 0
        assert len(sim.kinematics_state) == m.nq + 3 * m.nmocap


def test_clutter_20_expands_to_20_recordings():
    from datasets.suites import suite

    entries = suite("clutter-20")
    assert len(entries) == 20 and [e.seed for e in entries] == list(range(20))
    assert all(e.scene == "clutter" and e.duration_s == 150.0 for e in entries)
    assert entries[0].name == "clutter-000" and entries[-1].name == "clutter-019"
