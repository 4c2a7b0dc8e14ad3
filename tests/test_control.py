"""Turn decisions (Algorithm 3): signs, dead band, camera offset, the stage contract."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from eventkit.errors import ConfigError, EventkitError
from eventkit.perception.control import (
    CONTROL_DTYPE,
    CONTROL_INPUT_DTYPE,
    ControlConfig,
    Controller,
    camera_offset_m,
    control_inputs,
    decide,
    pole_offset_m,
)
from eventkit.perception.depth import DEPTH_DTYPE
from eventkit.perception.pole.detector import POLE_DTYPE

# Algorithm 3 as the paper states it (row by row, across the camera's axis), dead band 5 cm
PAPER = dict(rule="paper", yaw_compensation=False, deadband_m=0.05)
NO_CAMERA = ControlConfig(model_a=0.0, model_b=0.0, **PAPER)
TAN = math.tan(math.radians(32.5))  # tan(φ/2) = 0.63707
CX = 63.5  # the optical axis in pixel-index coordinates


def rows(t, l_px, d, head=np.nan, d_paper=np.nan):
    out = np.zeros(len(t), CONTROL_INPUT_DTYPE)
    out["t"], out["offset_px"], out["distance_robust"] = t, l_px, d
    out["distance"], out["head_angle"] = d_paper, head
    return out


def test_pole_offset_is_signed_pinhole_back_projection():
    # l = 96 at d = 2 m: 2 * (96 - 63.5) * 0.63707 / 64 = 0.64702 m to the right
    assert pole_offset_m(96, 2.0) == pytest.approx(2 * 32.5 * TAN / 64)
    # l = 16 at 1 m: 1 * (16 - 63.5) * 0.63707 / 64 = -0.47283 m (left)
    assert pole_offset_m(16, 1.0) == pytest.approx(-47.5 * TAN / 64)
    assert pole_offset_m(CX, 3.0) == 0


def test_yaw_compensation_by_hand():
    # the head yawed 0.2 rad left (+) sees a pole on the body's axis 0.2 rad right of its own
    f = 64 / TAN
    l_px = CX + f * math.tan(0.2)
    assert pole_offset_m(l_px, 2.0, 0.2, yaw_compensation=True) == pytest.approx(0, abs=1e-12)
    # uncompensated, the same pole reads d·tan(0.2) = 0.4054 m to the right
    assert pole_offset_m(l_px, 2.0, 0.2) == pytest.approx(2 * math.tan(0.2))
    # a pole 0.1 rad right of the body's axis at depth 2 m: D = 2 / cos(0.3), D·sin(0.1)
    l_px = CX + f * math.tan(0.3)
    got = pole_offset_m(l_px, 2.0, 0.2, yaw_compensation=True)
    assert got == pytest.approx(2 / math.cos(0.3) * math.sin(0.1))


def test_target_right_of_centre_turns_right():
    offset, cmd = decide(np.array([96.0, 32.0, 64.0]), 2.0, 0.0, NO_CAMERA)
    assert cmd.tolist() == [1, -1, 0]
    assert offset[0] > 0 > offset[1]


def test_dead_band():
    # at d = 1 m one pixel is 0.63707 / 64 = 0.009954 m; ε = 0.05 m is 5.02 px:
    # l = 68.5 -> 0.0498 m (inside: straight), 69.5 -> 0.0597 m (right), 57.5 -> left
    _, cmd = decide(np.array([68.5, 69.5, 58.5, 57.5]), 1.0, 0.0, NO_CAMERA)
    assert cmd.tolist() == [0, 1, 0, -1]
    _, cmd = decide(np.array([68.5]), 1.0, 0.0,
                    ControlConfig(model_a=0, model_b=0, **{**PAPER, "deadband_m": 0.0}))
    assert cmd.tolist() == [1]


def test_camera_offset_eq5():
    eq5 = ControlConfig(**PAPER)  # the paper's a = -0.124, b = -0.010
    # θ = 0.5 rad: -0.124 * 0.479426 - 0.010 = -0.069449 m
    assert camera_offset_m(0.5) == pytest.approx(-0.069449, abs=1e-6)
    # pole dead ahead of the camera, camera left of the axis by 0.0694 m: turn left
    offset, cmd = decide(CX, 2.0, 0.5, eq5)
    assert offset == pytest.approx(-0.069449, abs=1e-6) and cmd.tolist() == -1
    # θ = 0: only b = -0.010, inside the dead band
    assert decide(CX, 2.0, 0.0, eq5)[1].tolist() == 0
    # the camera offset cancels a pole seen 7 px right (at 1 m: +0.06968 m): straight
    offset, cmd = decide(CX + 7, 1.0, 0.5, eq5)
    assert offset == pytest.approx(7 * TAN / 64 - 0.069449, abs=1e-5) and cmd.tolist() == 0
    # unknown head angle: no camera term at all
    assert decide(CX, 2.0, np.nan, eq5)[0] == 0
    # the phase term: c·sin θ(t − lag), here -0.3 * sin(0.4) = -0.116825 m more
    assert camera_offset_m(0.5, 0.4, c=-0.3) == pytest.approx(-0.069449 - 0.116826,
                                                                 abs=1e-6)
    assert math.isnan(camera_offset_m(0.5, np.nan, c=-0.3))


def test_nan_depth_is_held_then_no_decision():
    inp = rows([0, 500_000, 1_000_000, 1_600_000, 2_000_000], 96.0,
               [2.0, np.nan, np.nan, np.nan, 1.0])
    no_default = ControlConfig(model_a=0, model_b=0, default_distance_m=0, **PAPER)
    out = Controller(no_default).process(inp)
    assert out.dtype == CONTROL_DTYPE
    # 0.5 s and 1.0 s after the last valid depth: held; 1.6 s: no row
    assert out["t"].tolist() == [0, 500_000, 1_000_000, 2_000_000]
    np.testing.assert_allclose(out["offset"], [2 * 32.5 * TAN / 64] * 3 + [32.5 * TAN / 64])
    assert out["command"].tolist() == [1, 1, 1, 1]
    no_hold = Controller(ControlConfig(hold_s=0, model_a=0, model_b=0,
                                       default_distance_m=0, **PAPER)).process(inp)
    assert no_hold["t"].tolist() == [0, 2_000_000]
    # with the default distance (1.5 m) the 1.6 s row steers by its bearing alone
    out = Controller(NO_CAMERA).process(inp)
    assert out["t"].tolist() == [0, 500_000, 1_000_000, 1_600_000, 2_000_000]
    assert out["offset"][3] == pytest.approx(1.5 * 32.5 * TAN / 64)


def test_implausible_distances_are_clipped():
    # 0.02 m (width noise at long range) is clipped to 0.3 m, 40 m to 5 m
    out = Controller(NO_CAMERA).process(rows([0, 1], 96.0, [0.02, 40.0]))
    np.testing.assert_allclose(out["offset"], [0.3 * 32.5 * TAN / 64, 5.0 * 32.5 * TAN / 64])


def test_paper_depth_field():
    inp = rows([0], 96.0, np.nan, d_paper=2.0)
    assert Controller(ControlConfig(model_a=0, model_b=0,
                                    default_distance_m=0, **PAPER)).process(inp).size == 0
    out = Controller(ControlConfig(depth="paper", model_a=0, model_b=0, **PAPER)).process(inp)
    assert out["command"].tolist() == [1]


def test_control_inputs_joins_poles_depths_and_head_angle():
    p = np.zeros(3, POLE_DTYPE)
    p["t"] = [50_000, 100_000, 150_000]
    p["offset"] = [60, 70, 80]
    d = np.zeros(3, DEPTH_DTYPE)
    d["t"] = p["t"]
    d["distance_robust"] = [1.0, 1.1, 1.2]
    d["distance"] = np.nan
    inp = control_inputs(p, d, head_t_us=[60_000, 100_000], head_angle_rad=[0.1, 0.2],
                         lag_us=40_000)
    # head: none before 60 000 -> NaN; at 100 000 -> 0.2 (sample at t); 150 000 -> 0.2
    assert np.isnan(inp["head_angle"][0])
    assert inp["head_angle"][1:].tolist() == [0.2, 0.2]
    # 40 ms earlier: 10 000 (none), 60 000 (0.1), 110 000 (0.2)
    assert np.isnan(inp["head_angle_lag"][0])
    assert inp["head_angle_lag"][1:].tolist() == [0.1, 0.2]
    assert inp["offset_px"].tolist() == [60, 70, 80]
    with pytest.raises(EventkitError, match="equal t"):
        control_inputs(p, d[:2])


def test_chunking_input_untouched_pickles():
    rng = np.random.default_rng(0)
    n = 400
    d = np.where(rng.random(n) < 0.2, np.nan, rng.uniform(0.5, 2.5, n))
    inp = rows(np.arange(n) * 50_000, rng.uniform(0, 127, n), d, rng.uniform(-0.5, 0.5, n))
    before = inp.copy()
    whole = Controller().process(inp)
    assert inp.tobytes() == before.tobytes()
    ctl = Controller()
    cuts = np.sort(rng.integers(0, n, 10))
    parts = [ctl.process(inp[a:b]) for a, b in zip(np.r_[0, cuts], np.r_[cuts, n],
                                                    strict=True)] + [ctl.finish()]
    assert np.concatenate(parts).tobytes() == whole.tobytes()
    ctl = Controller()
    first = ctl.process(inp[:200])
    assert not np.shares_memory(first, inp)
    clone = pickle.loads(pickle.dumps(ctl))
    assert ctl.process(inp[200:]).tobytes() == clone.process(inp[200:]).tobytes()
    ctl.reset()
    assert ctl.process(inp).tobytes() == whole.tobytes()


@pytest.mark.parametrize("periods", [1, 2])
def test_timed_rule_by_hand(periods):
    """Straight 6 s (settle) then 0.8 of ``periods`` 3.125 s periods of rows averaging 0.2 m
    right at 2 m: at 8.5 s (one period) or 11 s (two, the default) the robot turns right for
    atan(0.2 / 2) / 2.7 deg/s = 2.1146 s, then it is straight again and waits 6 s before it
    averages anew."""
    cfg = ControlConfig(model_a=0.0, model_b=0.0, yaw_compensation=False,
                        average_periods=periods)
    # long enough for two turns, too short for a third
    t = np.arange(0, 10_000_000 * (periods + 1), 50_000)
    l_px = CX + 0.1 * 64 / TAN  # d·tan β = 0.2 m at 2 m
    out = Controller(cfg).process(rows(t, l_px, 2.0, head=0.0))
    turn_us = math.degrees(math.atan(0.1)) / 2.7 * 1e6
    start = 6_000_000 + 2_500_000 * periods  # settle, then 0.8 * 3.125 s per period
    end = start + int(turn_us)  # the turn ends on time, in a row of its own
    ended = np.isnan(out["offset"])
    assert out["t"][ended].tolist()[0] == end and out["command"][ended].tolist()[0] == 0
    assert out["offset"][~ended] == pytest.approx(0.2)
    # straight from `end`: settle again (the first row 6 s after it), then the same average,
    # so the same decision
    again = (end + 6_000_000) // 50_000 * 50_000 + 50_000 + 2_500_000 * periods
    rest = out[~ended]
    expect = (((t >= start) & (t < end)) | (t >= again)).astype(int)
    second_end = again + int(turn_us)
    expect[t >= second_end] = 0
    assert rest["command"].tolist() == expect.tolist()
    # a turn whose detections stop still ends on time: `until` says the time has come
    ctl = Controller(cfg)
    first = ctl.process(rows(t[t <= start], l_px, 2.0, head=0.0))
    assert first["command"][-1] == 1
    late = ctl.process(rows(t[:0], l_px, 2.0), until=end + 1)
    assert late.tolist() == [(end, pytest.approx(np.nan, nan_ok=True), 0)]
    # inside the dead band (0.05 m < 0.10 m): it never turns
    quiet = Controller(cfg).process(rows(t, CX + 0.025 * 64 / TAN, 2.0, head=0.0))
    assert not quiet["command"].any()


def test_head_history_skips_repeats_and_forgets():
    from eventkit.perception.control import HeadHistory

    h = HeadHistory(keep_us=1_000)
    h.extend([0, 500], [0.1, 0.2])
    h.extend([500, 900, 1_600], [0.2, 0.3, 0.4])  # 500 is sent again, as the loop does
    assert h.t.tolist() == [900, 1_600] and h.angle.tolist() == [0.3, 0.4]
    with pytest.raises(EventkitError, match="one length"):
        h.extend([2_000], [0.1, 0.2])


@pytest.mark.parametrize(("kw", "name"), [
    (dict(rule="zigzag"), "rule"), (dict(turn_rate_deg_s=0), "turn_rate_deg_s"),
    (dict(settle_s=-1), "settle_s"), (dict(yaw_compensation=1), "yaw_compensation"),
    (dict(deadband_m=-0.1), "deadband_m"),
    (dict(model_a=math.inf), "model_a"),
    (dict(depth="best"), "depth"), (dict(hold_s=-1), "hold_s"),
])
def test_config_validation(kw, name):
    with pytest.raises(ConfigError, match=name):
        ControlConfig(**kw)
