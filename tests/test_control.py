"""Turn decisions (Algorithm 3): signs, dead band, camera offset, the stage contract."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from eventkit.control import (
    CONTROL_DTYPE,
    CONTROL_INPUT_DTYPE,
    ControlConfig,
    Controller,
    camera_offset_m,
    control_inputs,
    decide,
    pole_offset_m,
)
from eventkit.depth import DEPTH_DTYPE
from eventkit.errors import ConfigError, EventkitError
from eventkit.pole import POLE_DTYPE

NO_CAMERA = ControlConfig(model_a=0.0, model_b=0.0)
TAN = math.tan(math.radians(32.5))  # tan(φ/2) = 0.63707


def rows(t, l_px, d, head=np.nan, d_paper=np.nan):
    out = np.zeros(len(t), CONTROL_INPUT_DTYPE)
    out["t"], out["offset_px"], out["distance_robust"] = t, l_px, d
    out["distance"], out["head_angle"] = d_paper, head
    return out


def test_pole_offset_is_signed_pinhole_back_projection():
    # l = 96 at d = 2 m: 2 * (96 - 64) * 0.63707 / 64 = 0.63707 m to the right
    assert pole_offset_m(96, 2.0) == pytest.approx(2 * 32 * TAN / 64)
    # l = 16 at 1 m: 1 * (16 - 64) * 0.63707 / 64 = -0.47780 m (left)
    assert pole_offset_m(16, 1.0) == pytest.approx(-48 * TAN / 64)
    assert pole_offset_m(64, 3.0) == 0


def test_target_right_of_centre_turns_right():
    offset, cmd = decide(np.array([96.0, 32.0, 64.0]), 2.0, 0.0, NO_CAMERA)
    assert cmd.tolist() == [1, -1, 0]
    assert offset[0] > 0 > offset[1]


def test_dead_band():
    # at d = 1 m one pixel is 0.63707 / 64 = 0.009954 m; ε = 0.05 m is 5.02 px:
    # l = 69 -> 0.0498 m (inside: straight), l = 70 -> 0.0597 m (right), l = 58 -> left
    _, cmd = decide(np.array([69.0, 70.0, 59.0, 58.0]), 1.0, 0.0, NO_CAMERA)
    assert cmd.tolist() == [0, 1, 0, -1]
    _, cmd = decide(np.array([69.0]), 1.0, 0.0, ControlConfig(deadband_m=0.0, model_a=0,
                                                              model_b=0))
    assert cmd.tolist() == [1]


def test_camera_offset_eq5():
    # a = -0.124, b = -0.010, θ = 0.5 rad: -0.124 * 0.479426 - 0.010 = -0.069449 m
    assert camera_offset_m(0.5) == pytest.approx(-0.069449, abs=1e-6)
    # pole dead ahead of the camera, camera left of the axis by 0.0694 m: turn left
    offset, cmd = decide(64.0, 2.0, 0.5)
    assert offset == pytest.approx(-0.069449, abs=1e-6) and cmd.tolist() == -1
    # θ = 0: only b = -0.010, inside the dead band
    assert decide(64.0, 2.0, 0.0)[1].tolist() == 0
    # the camera offset cancels a pole seen 7 px right (at 1 m: +0.06968 m): straight
    offset, cmd = decide(71.0, 1.0, 0.5)
    assert offset == pytest.approx(7 * TAN / 64 - 0.069449, abs=1e-5) and cmd.tolist() == 0
    # unknown head angle: no camera term at all
    assert decide(64.0, 2.0, np.nan)[0] == 0


def test_nan_depth_is_held_then_no_decision():
    inp = rows([0, 500_000, 1_000_000, 1_600_000, 2_000_000], 96.0,
               [2.0, np.nan, np.nan, np.nan, 1.0])
    no_default = ControlConfig(model_a=0, model_b=0, default_distance_m=0)
    out = Controller(no_default).process(inp)
    assert out.dtype == CONTROL_DTYPE
    # 0.5 s and 1.0 s after the last valid depth: held; 1.6 s: no row
    assert out["t"].tolist() == [0, 500_000, 1_000_000, 2_000_000]
    np.testing.assert_allclose(out["offset"], [2 * 32 * TAN / 64] * 3 + [32 * TAN / 64])
    assert out["command"].tolist() == [1, 1, 1, 1]
    no_hold = Controller(ControlConfig(hold_s=0, model_a=0, model_b=0,
                                       default_distance_m=0)).process(inp)
    assert no_hold["t"].tolist() == [0, 2_000_000]
    # with the default distance (1.5 m) the 1.6 s row steers by its bearing alone
    out = Controller(NO_CAMERA).process(inp)
    assert out["t"].tolist() == [0, 500_000, 1_000_000, 1_600_000, 2_000_000]
    assert out["offset"][3] == pytest.approx(1.5 * 32 * TAN / 64)


def test_implausible_distances_are_clipped():
    # 0.02 m (width noise at long range) is clipped to 0.3 m, 40 m to 5 m
    out = Controller(NO_CAMERA).process(rows([0, 1], 96.0, [0.02, 40.0]))
    np.testing.assert_allclose(out["offset"], [0.3 * 32 * TAN / 64, 5.0 * 32 * TAN / 64])


def test_paper_depth_field():
    inp = rows([0], 96.0, np.nan, d_paper=2.0)
    assert Controller(ControlConfig(model_a=0, model_b=0,
                                    default_distance_m=0)).process(inp).size == 0
    out = Controller(ControlConfig(depth="paper", model_a=0, model_b=0)).process(inp)
    assert out["command"].tolist() == [1]


def test_control_inputs_joins_poles_depths_and_head_angle():
    p = np.zeros(3, POLE_DTYPE)
    p["t"] = [50_000, 100_000, 150_000]
    p["offset"] = [60, 70, 80]
    d = np.zeros(3, DEPTH_DTYPE)
    d["t"] = p["t"]
    d["distance_robust"] = [1.0, 1.1, 1.2]
    d["distance"] = np.nan
    inp = control_inputs(p, d, head_t_us=[60_000, 100_000], head_angle_rad=[0.1, 0.2])
    # head: none before 60 000 -> NaN; at 100 000 -> 0.2 (sample at t); 150 000 -> 0.2
    assert np.isnan(inp["head_angle"][0])
    assert inp["head_angle"][1:].tolist() == [0.2, 0.2]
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


@pytest.mark.parametrize(("kw", "name"), [
    (dict(deadband_m=-0.1), "deadband_m"), (dict(fov_deg=0), "fov_deg"),
    (dict(width=1), "width"), (dict(model_a=math.inf), "model_a"),
    (dict(depth="best"), "depth"), (dict(hold_s=-1), "hold_s"),
])
def test_config_validation(kw, name):
    with pytest.raises(ConfigError, match=name):
        ControlConfig(**kw)
