"""Head-motion calibration: a straight crawl, its FFT analysis and the Eq. 5 model fit.

The controller needs the camera's lateral offset from the head angle (Eq. 5,
``y = a·sin θ + b``). Like the paper, we get it from a straight run: the head's lateral
trajectory (camera position across the mean path) is analysed by FFT (frequency, amplitude)
and ``(a, b)`` is fitted by least squares. The result is cached on disk, keyed by the gait
and model configuration, and stored in every recording that uses it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from eventkit.errors import OutputBusyError
from eventkit.io.publish import written_atomically
from eventkit.perception.headmotion import (
    analyse_head_motion,
    fit_camera_offset_model,
    lateral_line,
)
from recorders.headangle import HeadAngle
from recorders.physics import SimConfig, SnakeSim

CACHE_ENV = "EVENTKIT_CACHE"
"""Environment variable naming the cache folder (default ``~/.cache/eventkit``)."""


def cache_dir() -> Path:
    """Folder of cached calibrations."""
    return Path(os.environ.get(CACHE_ENV, Path.home() / ".cache" / "eventkit"))


lateral_offsets = lateral_line
"""Signed distance of the camera from its mean straight path, m (+ = right of heading):
:func:`eventkit.perception.headmotion.lateral_line`, under the name this module gave it."""


def _key(config: SimConfig, duration_s: float, settle_s: float) -> str:
    text = json.dumps({"sim": dataclasses.asdict(config), "duration_s": duration_s,
                       "settle_s": settle_s, "version": 5}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_calibration(config: SimConfig, *, duration_s: float = 40.0,
                    settle_s: float = 10.0) -> dict[str, Any]:
    """Crawl straight on a bare floor and fit the head-motion model (no cache)."""
    sim = SnakeSim(None, config)
    period_s = 1.0 / config.cpg.frequency_hz
    head = HeadAngle(period_s=period_s)
    dt = config.control_dt
    n_settle = int(round(settle_s / dt))
    ts, xy, angle = [], [], []
    start_xy = np.array(sim.camera_pos[:2], np.float64)
    for i in range(int(round((settle_s + duration_s) / dt))):
        tick = sim.step(0)
        theta = head.update(tick.head_yaw, dt)
        if i >= n_settle:
            ts.append(tick.t_us)
            xy.append(tick.camera_pos[:2])
            angle.append(theta)
    t = np.asarray(ts, np.int64)
    lateral = lateral_line(t, np.asarray(xy))
    motion = analyse_head_motion(t, lateral)
    angle = np.asarray(angle)
    plain = fit_camera_offset_model(angle, lateral)
    # the phase term: the head angle a quarter gait period earlier
    shift = int(round(period_s / 4 / dt))
    model = fit_camera_offset_model(angle[shift:], lateral[shift:], angle[:-shift])
    xy = np.asarray(xy)
    speed = float(np.linalg.norm(xy[-1] - xy[0]) / ((t[-1] - t[0]) * 1e-6))
    lag = start_lag_s(t, xy, start_xy)
    turn_rate = _turn_rate_deg_s(sim, period_s)
    return {"frequency_hz": float(motion.frequency_hz), "amplitude_m": float(motion.amplitude_m),
            "period_s": period_s, "turn_rate_deg_s": turn_rate,
            "model_a": float(model.a), "model_b": float(model.b), "model_c": float(model.c),
            "model_lag_s": shift * dt, "model_rms_m": float(model.rms_residual_m),
            "eq5_a": float(plain.a), "eq5_b": float(plain.b),
            "eq5_rms_m": float(plain.rms_residual_m), "speed_m_s": speed,
            "start_lag_s": lag,
            "duration_s": duration_s, "settle_s": settle_s,
            "t": t[::10].tolist(), "lateral": lateral[::10].tolist(),
            "reconstructed": np.asarray(motion.reconstructed)[::10].tolist()}


def start_lag_s(t_us: np.ndarray, xy: np.ndarray, start_xy: np.ndarray) -> float:
    """The gait's start-up delay: when a steady crawl at the measured speed would have had
    to start to be where the crawl is (the time-axis intercept of its displacement), s.

    Parameters
    ----------
    t_us : (N,) int ndarray
        Times of the steady part of the crawl (after the settling), µs from the gait's start.
    xy : (N, 2) float ndarray
        The camera's position at those times, m.
    start_xy : (2,) float ndarray
        Its position at rest, before the gait started, m.

    Examples
    --------
    >>> t = np.arange(10, 50) * 1_000_000           # steady from 10 s on, 0.04 m/s ...
    >>> xy = np.stack([0.04 * (t * 1e-6 - 1.75), np.zeros(t.size)], axis=1)
    >>> round(start_lag_s(t, xy, np.zeros(2)), 6)   # ... as if it had started at 1.75 s
    1.75
    """
    u = xy[-1] - xy[0]
    u = u / np.linalg.norm(u)
    slope, intercept = np.polyfit(t_us * 1e-6, (xy - start_xy) @ u, 1)
    return float(-intercept / slope)


TURN_S = (4.0, 12.0)
"""The turning crawl: measured from 4 s after the turn command (the body has bent) to 12 s."""


def _turn_rate_deg_s(sim: SnakeSim, period_s: float) -> float:
    """How fast a right-turn command rotates the robot, deg/s, continuing ``sim``'s crawl.

    The rate is the slope of the head's yaw averaged over each gait period (which cancels
    the swing), fitted over :data:`TURN_S` of a turn.
    """
    dt = sim.config.control_dt
    n = int(round(period_s / dt))
    yaw = []
    for _ in range(int(round(TURN_S[1] / dt))):
        yaw.append(sim.step(1).head_yaw)
    y = np.unwrap(np.asarray(yaw))
    mean = np.convolve(y, np.ones(n) / n, mode="valid")  # centred at index + (n - 1) / 2
    tc = (np.arange(mean.size) + (n - 1) / 2) * dt
    sel = tc >= TURN_S[0]
    slope = np.polyfit(tc[sel], mean[sel], 1)[0]
    return float(abs(np.degrees(slope)))


def calibrate(config: SimConfig, *, duration_s: float = 40.0, settle_s: float = 10.0,
              use_cache: bool = True) -> dict[str, Any]:
    """The calibration for ``config``, from the cache when it has one."""
    path = cache_dir() / f"calibration-{_key(config, duration_s, settle_s)}.json"
    if use_cache and path.exists():
        try:
            return json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            pass  # a damaged cache entry is recomputed
    result = run_calibration(config, duration_s=duration_s, settle_s=settle_s)
    if use_cache:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with written_atomically(path) as tmp:
                tmp.write_text(json.dumps(result))
        except (OSError, OutputBusyError):  # no writable cache, or another process is
            pass  # writing the same entry: the calibration is simply recomputed next time
    return result
