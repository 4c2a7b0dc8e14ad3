"""Accuracy of every stage on the paper's two scenes, against the simulator's ground truth.

The targets are those of the issues; each test asserts its target. Where the project falls
short, the test is marked ``xfail(strict=True)`` with the value reached (2-core VM, seed 0),
so that the gap stays visible and a fix shows as an unexpected pass:

| metric | target | case 1 | case 2 |
| --- | --- | --- | --- |
| `pole_good_rate` (column ±2 px, width ±max(1 px, 10 %)) | ≥ 0.90 | 0.934 | 0.955 |
| `pole_good_near_rate` (true width > 20 px) | ≥ 0.80 | 0.94 | 0.97 |
| reached, command switches | reached, ≤ 6 | yes, 4 | yes, 4 |
| robust depth, median relative error, 2.5 → 0.5 m | ≤ 5 % | 2.2 % | 1.5 % |
| robust depth, worst 0.5 m bin | ≤ 10 % | 7.9 % (2–2.5 m) | 4.7 % (1.5–2 m) |
| head-motion frequency vs the gait's | within 2 % | 0.2 % | 0.4 % |
| replayed commands equal the online ones | identical | yes | yes |

With the realistic DVS (paper case 1, seed 0): reached, 4 switches, depth bins 1.4 / 2.5 /
5.6 / 5.8 %.
"""

from __future__ import annotations

import pytest

from pipelines.metrics import DEPTH_BINS_M, recording_metrics
from pipelines.replay import replay_file

SCENES = ["paper-case1", "paper-case2"]


@pytest.fixture(scope="module")
def metrics(paper_runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("accuracy")
    rows = {}
    for scene in SCENES:
        path, _ = paper_runs[scene]
        replay = replay_file(path, stage="all", out=out).output
        rows[scene] = recording_metrics(path, replay)
    return rows


def bin_errors(m: dict) -> dict:
    return {f"{lo:g}-{hi:g} m": m[f"depth_robust_{lo:g}_{hi:g}m_rel_err_median"]
            for lo, hi in DEPTH_BINS_M}


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_pole_good_rate(metrics, scene):
    assert metrics[scene]["pole_good_rate"] >= 0.90


KEEP_GOOD = {"paper-case1": 0.93, "paper-case2": 0.95}
"""The paper cases' good rates that target identity must keep (issue: look-alikes)."""


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_pole_good_rate_keeps_the_paper_level(metrics, scene):
    assert metrics[scene]["pole_good_rate"] >= KEEP_GOOD[scene]
    assert metrics[scene]["pole_good_near_rate"] >= 0.90


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_pole_good_near_rate_and_errors(metrics, scene):
    m = metrics[scene]
    assert m["pole_good_near_rate"] >= 0.80
    # every median comes with its p90; the columns stay within the good tolerance
    assert m["pole_col_abs_err_median_px"] <= 1.0
    assert m["pole_width_abs_err_p90_px"] >= m["pole_width_abs_err_median_px"]


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_reached_with_few_switches(metrics, scene):
    m = metrics[scene]
    assert m["reached"]
    assert m["control_switches"] <= 6


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_robust_depth_over_the_approach(metrics, scene):
    m = metrics[scene]
    assert m["depth_robust_approach_rel_err_median"] <= 0.05


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_robust_depth_in_every_bin(metrics, scene):
    errors = bin_errors(metrics[scene])
    assert all(e <= 0.10 for e in errors.values()), errors


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_eq4_is_reported_and_robust_is_far_better(metrics, scene):
    m = metrics[scene]
    paper = m["depth_paper_approach_rel_err_median"]
    robust = m["depth_robust_approach_rel_err_median"]
    assert 0 < paper <= 1.0  # Eq. 4 as worded: measured 81-84 % (noise on small widths)
    assert robust < 0.25 * paper


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_head_motion_frequency_and_replay_agreement(metrics, scene):
    m = metrics[scene]
    assert abs(m["headmotion_frequency_rel_err"]) <= 0.02
    assert m["control_identical"] and m["control_agreement"] == 1.0


@pytest.fixture(scope="module")
def realistic_case1(tmp_path_factory):
    """Paper case 1 recorded with the realistic DVS (noise, threshold mismatch, refractory
    period; seed 0), replayed: the depth and steering targets must not depend on the clean
    emulator (measured: bins 1.4 / 2.5 / 5.6 / 5.8 %, 4 switches)."""
    from recorders.loop import RecordConfig, record

    out = tmp_path_factory.mktemp("realistic")
    path = out / "paper-case1-realistic.h5"
    record(RecordConfig(scene="paper-case1", seed=0, duration_s=120, dvs="realistic"), path,
           progress=False)
    return recording_metrics(path, replay_file(path, stage="all", out=out).output)


@pytest.mark.slow
def test_depth_and_steering_hold_with_the_realistic_dvs(realistic_case1):
    m = realistic_case1
    assert m["reached"] and m["control_switches"] <= 6
    assert m["depth_robust_approach_rel_err_median"] <= 0.05
    errors = bin_errors(m)
    assert all(e <= 0.10 for e in errors.values()), errors
