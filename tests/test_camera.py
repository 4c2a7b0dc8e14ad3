"""One camera object, handed to every stage; no stage config holds a copy of it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eventkit.camera import DVS128, Camera
from eventkit.config import ConfigError, apply_overrides, dumps
from eventkit.perception.chain import Perception, default_configs
from eventkit.perception.pole.detector import PoleDetector
from eventkit.synthetic import pole_pair

GEOMETRY = {"sensor_width", "sensor_height", "width", "height", "fov_deg"}


def test_every_stage_sees_the_one_camera_it_was_handed():
    cam = Camera(width=240, height=180, fov_deg=60.0)
    chain = Perception(default_configs(), camera=cam)
    stages = [chain._pole, chain._depth, chain._control]
    assert all(s.config.camera is cam for s in stages)
    assert chain._lines.width == 240 and chain._lines.height == 180
    assert chain._pole.config.row_px == 90.0  # the sensor's middle row


def test_no_config_stores_or_takes_the_geometry():
    stored = json.loads(dumps(default_configs()))
    for section, values in stored.items():
        assert not (GEOMETRY & set(values)), section
    with pytest.raises(ConfigError, match="no parameter 'sensor_width'"):
        apply_overrides(default_configs(), ["pole.sensor_width=240"])


def test_a_pole_right_of_column_128_is_measured_on_a_wider_sensor():
    # column 150 is outside a DVS128: a 240-px sensor's detector must measure it there
    from eventkit.perception.snn import HoughSNN

    cam = Camera(width=240, height=180)
    ev = pole_pair(150, 10, n_events=12_000, duration_us=300_000, velocity_px_s=0,
                   width=240, height=180, rng=1)
    spikes = HoughSNN(width=240, height=180).process(ev)
    det = PoleDetector(camera=cam)
    poles = np.concatenate([det.process(spikes, events=ev), det.finish()])
    assert len(poles) and np.median(np.abs(poles["offset"] - 150)) < 2
    assert PoleDetector().config.camera == DVS128


def test_what_is_cached_per_config_is_cached_per_camera_too():
    # a config's equality (and hash) ignores its camera: a cache keyed by the config alone
    # would hand a 240-px detector the DVS128's sensor width
    from eventkit.perception.pole import _robust_kernel as K
    from eventkit.perception.pole.config import PoleConfig
    from eventkit.perception.pole.robust import kernel_params

    small, wide = PoleConfig(), PoleConfig().on(Camera(width=240, height=180))
    assert small == wide
    assert kernel_params(small)[K.P_SENSOR_W] == 128
    assert kernel_params(wide)[K.P_SENSOR_W] == 240
