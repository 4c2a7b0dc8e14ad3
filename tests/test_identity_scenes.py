"""Target identity in the closed loop: scenes whose look-alikes took the track before.

Each scene is recorded closed loop (seed as the scene number, clean DVS) and scored against
its own ground truth with the good rate of docs/metrics.md. The targets are issue 21's for
random-20 (every scene good ≥ 0.70, reached); the whole-suite tables are in
docs/metrics.md. Where a scene falls short, its test is ``xfail(strict=True)`` with the
value reached (2-core VM).
"""

from __future__ import annotations

import pytest

from pipelines.metrics import recording_metrics

GOOD = 0.70
"""random-20's per-scene target."""


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    """``{name: metrics row}`` of each scene, recorded on first use."""
    from recorders.loop import RecordConfig, record

    folder = tmp_path_factory.mktemp("identity")
    rows = {}

    def run(scene: str, seed: int, duration_s: float = 120.0) -> dict:
        name = f"{scene}-{seed:03d}"
        if name not in rows:
            path = folder / f"{name}.h5"
            record(RecordConfig(scene=scene, seed=seed, duration_s=duration_s), path,
                   progress=False)
            rows[name] = recording_metrics(path, None)
        return rows[name]

    return run


@pytest.mark.slow
def test_a_look_alike_behind_the_pole_does_not_take_it(closed_loop):
    # random-013: a dark cylinder 1.2 m behind a bright pole, nearer the view's centre
    # and stronger (docs/metrics.md); before target identity: good 0.37
    m = closed_loop("random", 13)
    assert m["reached"]
    assert m["pole_good_rate"] >= GOOD


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="reached: timeout 2.8 m short, good 0.00 (the dark "
                   "cylinder at -18 deg, as near the view's centre as the pole at +17 deg, "
                   "takes the first lock)")
def test_a_look_alike_as_central_as_the_pole(closed_loop):
    m = closed_loop("random", 1)
    assert m["reached"]
    assert m["pole_good_rate"] >= GOOD


@pytest.mark.slow
def test_clutter_look_alikes_aside_and_entering_late(closed_loop):
    # clutter-003: a dark target ahead, a bright look-alike 32 deg off and two moving ones
    # entering late (docs/simulator.md, "Clutter scenes")
    m = closed_loop("clutter", 3, 150.0)
    assert m["reached"]
    assert m["pole_good_rate"] >= 0.85


@pytest.mark.slow
def test_a_moving_target_is_followed_and_reached(closed_loop):
    # clutter-006: the target moves sideways at 1.2 cm/s and away at 0.6 cm/s, a dark
    # look-alike enters late
    m = closed_loop("clutter", 6, 150.0)
    assert m["reached"]
    assert m["pole_good_rate"] >= 0.85


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="reached: timeout 4.3 m short, good 0.00 (the bright "
                   "target's shaded edge makes no line at the start, so no pair of it is "
                   "pole-like; a dark look-alike 20 deg further out takes the first lock)")
def test_a_bright_target_among_dark_look_alikes(closed_loop):
    m = closed_loop("clutter", 5, 150.0)
    assert m["reached"]
    assert m["pole_good_rate"] >= 0.85
