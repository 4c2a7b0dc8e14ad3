"""The closed loop: physics, rendering, DVS emulation, online perception, CPG commands.

One control tick (2 ms) at a time: the CPG turns the current command into servo targets,
physics advances, and when the adaptive frame clock says so the head camera renders a
frame, the DVS emulator turns it into events, and the perception chain of
:mod:`eventkit.perception` (the very object replay runs) turns events into spikes, poles,
depths and turn commands. Everything is streamed into a schema-1 recording.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eventkit._version import __version__
from eventkit.config import apply_overrides, check_numbers, parse_set, to_jsonable
from eventkit.errors import ConfigError
from eventkit.perception import GROUP_DTYPES, Perception, default_configs
from eventkit.recording import RecordingWriter
from recorders.calibration import calibrate
from recorders.dvs import DVSConfig, DVSEmulator, log_intensity, next_step_us
from recorders.headangle import HeadAngle
from recorders.physics import SimConfig, SnakeSim
from recorders.render import make_renderer
from recorders.scenes import SCENE_NAMES, make_scene

OUTCOMES = ("reached", "timeout", "failed")


@dataclass(frozen=True, kw_only=True)
class RecordConfig:
    """What ``eventkit record`` records."""

    scene: str = "paper-case2"
    """Scene name (``paper-case1``, ``paper-case2``, ``random``)."""
    seed: int = 0
    """Seed of the scene (``random``), the DVS noise and the simulation."""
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
        if self.scene not in SCENE_NAMES:
            raise ConfigError(f"--scene {self.scene}: choose one of {', '.join(SCENE_NAMES)}")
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


@dataclass
class Timers:
    """Wall time spent per part of the loop, s."""

    physics: float = 0.0
    render: float = 0.0
    emulate: float = 0.0
    perception: float = 0.0
    io: float = 0.0
    frames: int = 0


@dataclass(frozen=True)
class RecordResult:
    """How a recording ended."""

    path: Path
    outcome: str
    t_s: float
    distance_m: float
    events: int
    wall_s: float
    timers: dict[str, float] = field(default_factory=dict)
    reason: str = ""

    def summary(self) -> str:
        """The last line ``eventkit record`` prints: outcome, time and distance first."""
        why = f" ({self.reason})" if self.reason else ""
        return (f"{self.outcome} at t={self.t_s:.2f} s, distance {self.distance_m:.3f} m"
                f"{why}: {self.events} events in {self.path}")


class Interrupted(KeyboardInterrupt):
    """SIGTERM, turned into the same path as Ctrl-C."""


def resolve_configs(config: RecordConfig, sets=()) -> dict[str, Any]:
    """Every configuration of a recording: record, sim, dvs and the perception stages."""
    configs = default_configs() | {
        "record": config,
        "sim": SimConfig(),
        "dvs": DVSConfig.preset(config.dvs),
    }
    return apply_overrides(configs, sets)


_COLUMN_DTYPES = {"t": np.int64, "joint_pos": np.float32, "joint_target": np.float32,
                  "head_angle": np.float64, "command": np.int8, "camera_pos": np.float64,
                  "camera_quat": np.float64, "body_pos": np.float32,
                  "pole_depth": np.float64, "pole_distance": np.float64,
                  "pole_width_px": np.float32, "pole_offset_px": np.float32}
"""dtypes of the /robot and /ground_truth columns (docs/format.md, "Simulated recordings")."""

_HEAD_DTYPE = np.dtype([("t", "<i8"), ("a", "<f8")])


class ClosedLoop:
    """The running loop; :meth:`run` drives it to an outcome, writing into ``writer``."""

    def __init__(self, configs: dict[str, Any], writer: RecordingWriter | None):
        rc: RecordConfig = configs["record"]
        self.configs, self.writer, self.rc = configs, writer, rc
        self.scene = make_scene(rc.scene, rng=rc.seed)
        self.sim = SnakeSim(self.scene, configs["sim"], rng=rc.seed)
        self.renderer = make_renderer(self.sim.model, rc.renderer)
        self.dvs = DVSEmulator(configs["dvs"], rng=np.random.default_rng(rc.seed + 1))
        self.perception = Perception(configs)
        self.head = HeadAngle(period_s=1.0 / configs["sim"].cpg.frequency_hz)
        self.timers = Timers()
        self.command = 0
        self.n_events = 0
        self._pending_events: list[np.ndarray] = []
        self._pending_head: list[tuple[int, float]] = []
        self._robot: dict[str, list] = {"t": [], "joint_pos": [], "joint_target": [],
                                       "head_angle": [], "command": []}
        self._truth: dict[str, list] = {k: [] for k in (
            "t", "camera_pos", "camera_quat", "body_pos", "pole_depth", "pole_distance",
            "pole_width_px", "pole_offset_px")}
        self._prev_frame: np.ndarray | None = None
        self._prev_frame_t = 0
        self._next_frame_t = 0
        self._last_flush_t = 0
        self.last_distance = math.nan
        """Camera-to-pole distance at the last ground-truth sample, m."""

    def run(self, on_progress: Callable[[int, int], None] | None = None) -> tuple[str, str]:
        """Step until an outcome; returns ``(outcome, reason)``."""
        rc = self.rc
        tick_us = self.sim.config.tick_us
        end_us = int(round(rc.duration_s * 1e6))
        self._frame(0)
        while True:
            start = time.perf_counter()
            tick = self.sim.step(self.command)
            self.timers.physics += time.perf_counter() - start
            theta = self.head.update(tick.head_yaw, tick_us * 1e-6)
            self._log_tick(tick, theta)
            if tick.t_us >= self._next_frame_t:
                self._frame(tick.t_us)
            outcome = self._outcome(tick)
            if outcome is not None or tick.t_us >= end_us:
                self.flush()
                return outcome or ("timeout", "time limit")
            if tick.t_us - self._last_flush_t >= rc.event_flush_us:
                self.flush()
                if on_progress is not None:
                    on_progress(tick.t_us, self.n_events)

    # --- one frame ------------------------------------------------------------------------
    def _frame(self, t_us: int) -> None:
        start = time.perf_counter()
        frame = self.renderer.render(self.sim.physics.data)
        mid = time.perf_counter()
        events = self.dvs.process(frame, t_us)
        end = time.perf_counter()
        self.timers.render += mid - start
        self.timers.frames += 1
        self.timers.emulate += end - mid
        self._schedule_next(frame, t_us)
        self._pending_events.append(events)
        self.n_events += len(events)
        self._perceive(events, t_us)

    def _schedule_next(self, frame: np.ndarray, t_us: int) -> None:
        tick_us = self.sim.config.tick_us
        log_frame = log_intensity(frame)
        if self._prev_frame is None:
            dt = tick_us
        else:
            diff = np.abs(log_frame - self._prev_frame).ravel()
            change = float(np.percentile(diff, self.rc.change_percentile))
            dt = next_step_us(change, max(t_us - self._prev_frame_t, tick_us),
                              max_change=self.rc.max_log_change, min_dt_us=tick_us,
                              max_dt_us=self.rc.max_frame_us)
        self._prev_frame, self._prev_frame_t = log_frame, t_us
        self._next_frame_t = t_us + max(tick_us, dt // tick_us * tick_us)

    def _head_samples(self) -> np.ndarray:
        """Head-angle samples since the last frame and the one before (what control needs)."""
        return np.array(self._pending_head[-64:], dtype=_HEAD_DTYPE)

    def _write_online(self, out: dict[str, np.ndarray]) -> None:
        for group, rows in out.items():
            self.writer.append_group(f"online/{group}",
                                     **{k: rows[k] for k in rows.dtype.names})

    def _perceive(self, events: np.ndarray, t_us: int) -> None:
        start = time.perf_counter()
        head = self._head_samples()
        out = self.perception.process(events, until=t_us + 1, head_t_us=head["t"],
                                      head_angle_rad=head["a"])
        self._pending_head = self._pending_head[-1:]
        self.timers.perception += time.perf_counter() - start
        control = out.get("control")
        if control is not None and len(control):
            self.command = int(control["command"][-1])
        self._write_online(out)

    # --- logging ----------------------------------------------------------------------------
    def _log_tick(self, tick, theta: float) -> None:
        self._pending_head.append((tick.t_us, theta))
        r = self._robot
        r["t"].append(tick.t_us)
        r["joint_pos"].append(tick.joint_pos)
        r["joint_target"].append(tick.joint_target)
        r["head_angle"].append(theta)
        r["command"].append(tick.command)
        if self.sim.state.tick % self.rc.ground_truth_every == 0:
            gt = self.sim.ground_truth
            g = self._truth
            g["t"].append(tick.t_us)
            g["camera_pos"].append(tick.camera_pos)
            g["camera_quat"].append(tick.camera_quat)
            g["body_pos"].append(self.sim.body_pos)
            g["pole_depth"].append(gt.depth)
            g["pole_distance"].append(gt.distance)
            g["pole_width_px"].append(gt.width_px)
            g["pole_offset_px"].append(gt.offset_px)
            self.last_distance = gt.distance

    def flush(self) -> None:
        """Hand pending events, robot and ground-truth rows to the writer."""
        start = time.perf_counter()
        if self._pending_events:
            self.writer.append(np.concatenate(self._pending_events))
            self._pending_events = []
        for group, cols in (("robot", self._robot), ("ground_truth", self._truth)):
            if cols["t"]:
                self.writer.append_group(group, **{k: np.asarray(v, _COLUMN_DTYPES[k])
                                                   for k, v in cols.items()})
                for v in cols.values():
                    v.clear()
        self._last_flush_t = self.sim.t_us
        self.timers.io += time.perf_counter() - start

    def _outcome(self, tick) -> tuple[str, str] | None:
        if self.last_distance <= self.rc.reach_distance_m:  # False while NaN
            return "reached", ""
        pos = tick.camera_pos
        if not np.all(np.isfinite(pos)):
            return "failed", "simulation diverged"
        if pos[2] > 0.5 or pos[2] < -0.05:
            return "failed", f"the head left the floor (z = {pos[2]:.3f} m)"
        return None

    def finish(self) -> None:
        """Flush the perception chain's last slot into ``/online``."""
        head = self._head_samples()
        self._write_online(self.perception.finish(head_t_us=head["t"],
                                                  head_angle_rad=head["a"]))


CALIBRATED = {"control.model_a": "model_a", "control.model_b": "model_b",
              "control.model_c": "model_c", "control.model_lag_s": "model_lag_s",
              "control.period_s": "period_s", "control.turn_rate_deg_s": "turn_rate_deg_s",
              "depth.speed_m_s": "speed_m_s", "depth.period_s": "period_s",
              "depth.settle_s": "period_s"}
"""Settings the gait calibration provides: ``section.field`` -> the calibration's key."""


def apply_calibration(configs: dict[str, Any], calibration: dict, sets=()) -> dict[str, Any]:
    """The configs with the calibration's values, except where ``--set`` named the field.

    Examples
    --------
    >>> from eventkit.perception import default_configs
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


def _sigterm(signum, frame):
    raise Interrupted()


def record(config: RecordConfig, out, *, sets=(), force: bool = False,
           progress: bool | None = None) -> RecordResult:
    """Record one closed-loop run into ``out`` (schema 1) and say how it ended.

    Ctrl-C and SIGTERM stop the run and keep the file under ``out`` with ``complete=False``
    (before the run starts they leave nothing); any error leaves nothing; a SIGKILL leaves
    ``out.partial``, readable up to its last flush (≤ 1 s lost).
    """
    configs = resolve_configs(config, sets)
    calibration = calibrate(configs["sim"], duration_s=config.calibration_s)
    configs = apply_calibration(configs, calibration, sets)
    loop = ClosedLoop(configs, None)  # scene, physics, renderer: if they fail, no file exists
    loop.writer = writer = RecordingWriter(out, width=128, height=128, source="sim",
                                           t_offset=0, force=force,
                                           config=_config_json(configs))
    try:
        _write_static(writer, loop, calibration)
        return _run(loop, config, progress)
    except BaseException:
        writer.discard()  # a no-op once the file is closed under its name
        raise


def _run(loop: ClosedLoop, config: RecordConfig, progress: bool | None) -> RecordResult:
    """Drive ``loop`` to an outcome (Ctrl-C/SIGTERM end it as ``interrupted``), then close."""
    from tqdm import tqdm

    writer = loop.writer
    previous = signal.signal(signal.SIGTERM, _sigterm)
    started = time.perf_counter()
    bar = tqdm(total=config.duration_s, unit="sim s", desc=f"record {config.scene}",
               disable=None if progress is None else not progress,
               bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} sim s [{elapsed}{postfix}]")

    def on_progress(t_us: int, n_events: int) -> None:
        wall = time.perf_counter() - started
        bar.n = t_us / 1e6
        bar.set_postfix_str(f"{t_us / 1e6 / wall:.2f}x real time, "
                            f"{n_events / max(t_us / 1e6, 1e-9) / 1e3:.0f} kev/s")

    complete = False
    try:
        outcome, reason = loop.run(on_progress)
        loop.finish()
        complete = True
    except KeyboardInterrupt:
        loop.flush()
        outcome, reason = "failed", "interrupted"
    finally:
        bar.close()
        signal.signal(signal.SIGTERM, previous)
    writer.set_attrs("/", outcome=outcome, outcome_reason=reason,
                     timers=_json(dataclasses.asdict(loop.timers)))
    path = writer.close(complete=complete)
    return RecordResult(path, outcome, loop.sim.t_us / 1e6,
                        float(loop.last_distance), loop.n_events,
                        time.perf_counter() - started, dataclasses.asdict(loop.timers), reason)


def _json(value) -> str:
    import json

    return json.dumps(value, sort_keys=True)


def _config_json(configs: dict[str, Any]) -> dict[str, Any]:
    out = to_jsonable(configs)
    out["eventkit"] = __version__
    return out


def _write_static(writer: RecordingWriter, loop: ClosedLoop, calibration: dict) -> None:
    writer.set_attrs("scene", scene=loop.scene.to_json(), name=loop.rc.scene)
    scalars = {k: v for k, v in calibration.items() if not isinstance(v, list)}
    writer.set_attrs("online/headmotion", **scalars)
    writer.append_group("online/headmotion", t=np.asarray(calibration["t"], np.int64),
                        lateral=np.asarray(calibration["lateral"], np.float64))
    for group in loop.perception.groups:  # empty groups exist even if nothing was detected
        for name, dt in GROUP_DTYPES[group].fields.items():
            writer.append_group(f"online/{group}", **{name: np.empty(0, dt[0])})
