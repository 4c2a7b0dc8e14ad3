"""The gait calibration fills the settings it knows, except those the user set."""

from __future__ import annotations

import pytest

from eventkit.perception.chain import default_configs
from recorders.loop import CALIBRATED, apply_calibration, resolve_configs

CALIBRATION = {"model_a": 0.0575, "model_b": -0.0003, "model_c": -0.3154, "model_lag_s": 0.782,
               "period_s": 3.125, "turn_rate_deg_s": 2.86, "speed_m_s": 0.0395,
               "start_lag_s": 1.8}


def test_calibration_fills_every_field_it_knows():
    out = apply_calibration(default_configs(), CALIBRATION)
    for key, name in CALIBRATED.items():
        section, field = key.split(".")
        assert getattr(out[section], field) == CALIBRATION[name], key


def test_an_explicit_setting_wins_and_is_what_the_file_records():
    from recorders.loop import RecordConfig

    sets = ["control.model_a=-0.124", "depth.speed_m_s=0.05", "depth.start_lag_s=0"]
    configs = apply_calibration(resolve_configs(RecordConfig(), sets), CALIBRATION, sets)
    assert configs["control"].model_a == -0.124      # the user's, not the calibration's
    assert configs["depth"].speed_m_s == 0.05
    assert configs["depth"].start_lag_s == 0.0   # a user can switch the start-up model off
    assert configs["control"].model_c == pytest.approx(-0.3154)  # the rest: calibrated
    assert configs["control"].turn_rate_deg_s == pytest.approx(2.86)


def test_a_calibration_without_a_key_leaves_the_default():
    out = apply_calibration(default_configs(), {"model_a": 0.1})
    assert out["control"].model_a == 0.1
    assert out["control"].turn_rate_deg_s == default_configs()["control"].turn_rate_deg_s
