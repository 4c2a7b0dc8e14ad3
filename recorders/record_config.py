"""What ``eventkit record`` records: :class:`RecordConfig`, every stage's configuration, and
the gait calibration's values in them.

Part of the closed-loop recorder (:mod:`recorders.loop`, which re-exports these names).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from eventkit.config import apply_overrides, check_numbers, parse_set
from eventkit.errors import ConfigError
from eventkit.perception.chain import default_configs
from eventkit.scene.file import load_scene
from recorders.dvs import DVSConfig
from recorders.physics import SimConfig


@dataclass(frozen=True, kw_only=True)
class RecordConfig:
    """What ``eventkit record`` records."""

    scene: str = "paper-case2"
    """The scene, as given to ``--scene``: a built-in name (``paper-case1``, ``paper-case2``,
    ``random``, ``clutter``), a scene file ``.json`` or a recording ``.h5`` whose stored scene
    is reused (:func:`eventkit.scene.file.load_scene`; ours: the paper's case 2)."""
    seed: int = 0
    """Seed of the scene (``random``, ``clutter``), the DVS noise and the simulation (ours)."""
    duration_s: float = 120.0
    """Time limit, simulated s."""
    dvs: str = "clean"
    """DVS emulator preset: ``clean`` or ``realistic``."""
    renderer: str = "auto"
    """``auto`` (EGL, falling back to ray casting), ``egl`` or ``raycast``."""
    max_frame_us: int = 10_000
    """Longest interval between rendered frames, µs (ours: 100 frames/s at least)."""
    max_log_change: float = 0.1
    """Adaptive sampling bound on the per-pixel log-intensity change between frames (ESIM;
    half the DVS threshold), taken at the ``change_percentile`` of the pixels."""
    change_percentile: float = 99.0
    """Percentile of the pixels' |Δ log I| that the bound applies to (ours: without
    anti-aliasing an edge pixel flips by ~2.4 in log intensity when the edge moves a fraction
    of a pixel, so ESIM's maximum would pin the frame rate at 500 Hz; the 99th percentile
    follows the image's motion, measured in docs/simulator.md)."""
    reach_distance_m: float = 0.25
    """The pole counts as reached when the camera is this close to its axis, m (ours)."""
    ground_truth_every: int = 5
    """Ground truth is logged every this many control ticks (10 ms)."""
    calibration_s: float = 40.0
    """Length of the straight calibration run for the head-motion model, s."""
    event_flush_us: int = 100_000
    """Events are written to the file in blocks of this much simulated time, µs."""

    def __post_init__(self) -> None:
        if not isinstance(self.scene, str) or not self.scene:
            raise ConfigError(f"--scene {self.scene!r}: give a scene name, a scene file .json "
                              "or a recording .h5")
        if self.dvs not in ("clean", "realistic"):
            raise ConfigError(f"--dvs {self.dvs}: choose clean or realistic")
        if not 0 < self.duration_s < math.inf:
            raise ConfigError(f"--duration {self.duration_s}: must be a positive number of "
                              "seconds")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"--seed {self.seed}: must be an integer >= 0")
        # Checked here, before the output exists (a bad value used to fail mid-run).
        check_numbers("record", self, ("max_frame_us", "max_log_change", "calibration_s",
                                       "event_flush_us", "ground_truth_every"), strict=True)
        check_numbers("record", self, ("reach_distance_m", "change_percentile"))
        if self.change_percentile > 100:
            raise ConfigError(f"record.change_percentile={self.change_percentile}: must be "
                              "at most 100")
        load_scene(self.scene, seed=self.seed)  # last: a file is read (before any output)


def resolve_configs(config: RecordConfig, sets=()) -> dict[str, Any]:
    """Every configuration of a recording: record, sim, dvs and the perception stages."""
    configs = default_configs() | {
        "record": config,
        "sim": SimConfig(),
        "dvs": DVSConfig.preset(config.dvs),
    }
    return apply_overrides(configs, sets)


CALIBRATED = {"control.model_a": "model_a", "control.model_b": "model_b",
              "control.model_c": "model_c", "control.model_lag_s": "model_lag_s",
              "control.period_s": "period_s", "control.turn_rate_deg_s": "turn_rate_deg_s",
              "depth.speed_m_s": "speed_m_s", "depth.period_s": "period_s",
              "depth.start_lag_s": "start_lag_s"}
"""Settings the gait calibration provides: ``section.field`` -> the calibration's key."""


def apply_calibration(configs: dict[str, Any], calibration: dict, sets=()) -> dict[str, Any]:
    """The configs with the calibration's values, except where ``--set`` named the field.

    Examples
    --------
    >>> from eventkit.perception.chain import default_configs
    >>> cal = {"model_a": 0.1, "model_b": 0.0, "model_c": -0.3, "model_lag_s": 0.78,
    ...        "speed_m_s": 0.0395}
    >>> out = apply_calibration(default_configs(), cal, ["control.model_a=-0.124"])
    >>> out["control"].model_a, out["control"].model_c, out["depth"].speed_m_s
    (-0.124, -0.3, 0.0395)
    """
    explicit = {".".join(parse_set(item)[:2]) for item in sets}
    out = dict(configs)
    for key, name in CALIBRATED.items():
        section, field_name = key.split(".")
        if key in explicit or name not in calibration or section not in out:
            continue
        out[section] = dataclasses.replace(out[section],
                                           **{field_name: float(calibration[name])})
    return out
