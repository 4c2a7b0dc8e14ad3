"""The closed loop: physics, rendering, DVS emulation, online perception, CPG commands.

One control tick (2 ms) at a time: the CPG turns the current command into servo targets,
physics advances, and when the adaptive frame clock says so the head camera renders a
frame, the DVS emulator turns it into events, and the perception chain of
:mod:`eventkit.perception.chain` (the very object replay runs) turns events into spikes, poles,
depths and turn commands. Everything is streamed into a schema-1 recording.

Rendering, the emulator and the frame clock run in a second process where the machine has
two CPUs (:mod:`recorders.framesource`); the simulation then steps ahead of perception and
steps again where perception changed the command, and the recording is the same, bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from eventkit._version import __version__
from eventkit.config import to_jsonable
from eventkit.io.publish import interrupt
from eventkit.io.recording import RecordingWriter
from eventkit.io.schema import GROUND_TRUTH, HEADMOTION, ROBOT, SCENE, SCENE_ATTR, online
from eventkit.perception.chain import GROUP_DTYPES, Perception
from eventkit.scene.file import load_scene
from recorders.calibration import calibrate
from recorders.dvs import DVSEmulator
from recorders.framesource import FrameClock, LocalFrames, WorkerError, WorkerFrames
from recorders.headangle import HeadAngle
from recorders.physics import SnakeSim
from recorders.record_config import (  # noqa: F401  (re-exported: recorders.loop's API)
    CALIBRATED,
    RecordConfig,
    apply_calibration,
    resolve_configs,
)
from recorders.render import make_renderer

OUTCOMES = ("reached", "timeout", "failed")


@dataclass
class Timers:
    """Wall time spent per part of the loop, s."""

    physics: float = 0.0
    render: float = 0.0
    emulate: float = 0.0
    perception: float = 0.0
    io: float = 0.0
    frames: int = 0
    wait: float = 0.0
    """Waiting for the render process (0 without one), s."""
    rollbacks: int = 0
    """Times the simulation stepped ahead under a command perception then changed."""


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


_COLUMN_DTYPES = {"t": np.int64, "joint_pos": np.float32, "joint_target": np.float32,
                  "head_angle": np.float64, "command": np.int8, "camera_pos": np.float64,
                  "camera_quat": np.float64, "body_pos": np.float32,
                  "pole_depth": np.float64, "pole_distance": np.float64,
                  "pole_width_px": np.float32, "pole_offset_px": np.float32}
"""dtypes of the /robot and /ground_truth columns (docs/format.md, "Simulated recordings")."""

_HEAD_DTYPE = np.dtype([("t", "<i8"), ("a", "<f8")])


class _Ahead(NamedTuple):
    """A tick stepped ahead of perception, with the state after it."""

    t_us: int
    rec: _TickRecord
    snap: Any
    """:class:`recorders.physics.SimSnapshot` after the tick (None if stepping failed)."""


class _TickRecord(NamedTuple):
    """A stepped tick, to be logged once its command is final."""

    tick: Any
    gt: Any
    """The pole's ground truth at the tick (every ``ground_truth_every`` ticks), or None."""
    body_pos: Any
    error: BaseException | None
    """What stepping raised (the tick is then missing), raised when it would be logged."""


LOOKAHEAD_FRAMES = 3
"""With a render process, the simulation steps ahead of perception by this many of the
longest frame intervals (ours: 30 ms, three frames or more, so the worker seldom waits for
a state; a command change then redoes at most 15 ticks)."""


def default_workers() -> int:
    """2 (render in a second process) on a machine with at least two CPUs, else 1 (also in
    a daemonic process, a pool's worker, which may not start children)."""
    import multiprocessing

    if multiprocessing.current_process().daemon:
        return 1
    return 2 if (os.cpu_count() or 1) >= 2 else 1


class ClosedLoop:
    """The running loop; :meth:`run` drives it to an outcome, writing into ``writer``.

    ``workers``: 2 renders in a second process (:class:`recorders.framesource.WorkerFrames`),
    1 in this one; None picks 2 where the machine has at least two CPUs. The recording is
    the same either way, bit for bit (tested).
    """

    def __init__(self, configs: dict[str, Any], writer: RecordingWriter | None, *,
                 workers: int | None = None):
        rc: RecordConfig = configs["record"]
        self.configs, self.writer, self.rc = configs, writer, rc
        self.scene = load_scene(rc.scene, seed=rc.seed)
        self.sim = SnakeSim(self.scene, configs["sim"], rng=rc.seed)
        clock = dict(tick_us=self.sim.config.tick_us, max_frame_us=rc.max_frame_us,
                     max_log_change=rc.max_log_change, change_percentile=rc.change_percentile)
        self.perception = Perception(configs)
        self.head = HeadAngle(period_s=1.0 / configs["sim"].cpg.frequency_hz)
        self.workers = default_workers() if workers is None else int(workers)
        dvs = dict(config=configs["dvs"], rng=np.random.default_rng(rc.seed + 1))
        self.renderer = self.dvs = None
        if self.workers >= 2:
            try:
                self.frames = WorkerFrames(self.sim.model, rc.renderer, dvs, clock)
            except (OSError, WorkerError) as e:
                if workers is not None:
                    raise
                warnings.warn(f"record: no render process ({e}); rendering in this one",
                              RuntimeWarning, stacklevel=2)
                self.workers = 1
        if self.workers < 2:
            self.renderer = make_renderer(self.sim.model, rc.renderer)
            self.dvs = DVSEmulator(**dvs)
            self.frames = LocalFrames(self.renderer, self.dvs, FrameClock(**clock))
        self.timers = Timers()
        self.command = 0
        self.n_events = 0
        self.t_us = 0
        """Time of the last tick logged, µs (the simulation may have stepped ahead)."""
        self._epoch = 0
        self._pending_events: list[np.ndarray] = []
        self._pending_online: dict[str, list[np.ndarray]] = {}
        self._pending_head: list[tuple[int, float]] = []
        self._robot: dict[str, list] = {"t": [], "joint_pos": [], "joint_target": [],
                                       "head_angle": [], "command": []}
        self._truth: dict[str, list] = {k: [] for k in (
            "t", "camera_pos", "camera_quat", "body_pos", "pole_depth", "pole_distance",
            "pole_width_px", "pole_offset_px")}
        self._last_flush_t = 0
        self._last_tick = None
        self.last_distance = math.nan
        """Camera-to-pole distance at the last ground-truth sample, m."""

    def close(self) -> None:
        """Stop the render process (or free the renderer)."""
        self.frames.close()

    def run(self, on_progress: Callable[[int, int], None] | None = None) -> tuple[str, str]:
        """Step until an outcome; returns ``(outcome, reason)``.

        The order is the sequential loop's, tick by tick: step under the command in force,
        log the tick, and at a frame tick render, emulate, perceive (which may change the
        command), then check the outcome and flush. With a render process the simulation
        runs ahead of perception (see :meth:`_run_ahead`); the recording is the same.
        """
        end_us = int(round(self.rc.duration_s * 1e6))
        if self.frames.is_async:
            return self._run_ahead(on_progress, end_us)
        return self._run_in_step(on_progress, end_us)

    def _run_in_step(self, on_progress, end_us: int) -> tuple[str, str]:
        """Render here: frame, perceive, then step to the next frame under the new command."""
        sim, frames = self.sim, self.frames
        frames.submit(self._epoch, 0, 0, sim.physics.data)
        index = 0
        while True:
            res = self._collect()
            self._frame_events(res)
            if index > 0:
                done = self._after_tick(res.t_us, end_us, on_progress, self._last_tick)
                if done is not None:
                    return done
            next_t = res.next_t_us
            ticks = []
            while sim.t_us < min(next_t, end_us):
                ticks.append(self._step())
                if ticks[-1].error is not None:
                    break
            if next_t <= end_us and ticks[-1].error is None:
                frames.submit(self._epoch, index + 1, next_t, sim.physics.data)
            for rec in ticks:
                self._commit(rec)
                if rec.tick.t_us != next_t:
                    done = self._after_tick(rec.tick.t_us, end_us, on_progress, rec.tick)
                    if done is not None:
                        return done
            index += 1

    def _run_ahead(self, on_progress, end_us: int) -> tuple[str, str]:
        """Render in the worker while this process perceives and steps ahead.

        The simulation steps ahead of the last frame perceived by ``LOOKAHEAD_FRAMES``
        longest frame intervals, under the current command, keeping a snapshot after every
        tick and sending the ticks' states to the worker (a batch per stepping), which
        renders and emulates the frames its clock picks as soon as their states are there,
        ahead of perception. If perceiving a frame changes the command, the ticks after that
        frame are undone (:meth:`SnakeSim.restore`) and stepped again in a new epoch, and
        the worker makes the frames after it again. Ticks are logged only once the frames
        before them are perceived, so their command is final.
        """
        sim, frames = self.sim, self.frames
        tick_us = sim.config.tick_us
        reach = LOOKAHEAD_FRAMES * (self.rc.max_frame_us // tick_us) * tick_us
        self._ahead: deque[_Ahead] = deque()
        self._ready: deque = deque()  # replies of this epoch, not perceived yet
        pool: list = []
        base = sim.snapshot()  # the state after the last frame tick logged
        frames.publish(self._epoch, [sim.t_us], [sim.kinematics_state])
        self._step_ahead(pool, min(reach, end_us))
        index = 0
        while True:
            res = self._collect()
            next_t = res.next_t_us
            command = self.command  # what the ticks ahead were stepped under
            self._frame_events(res)
            if index > 0:
                done = self._after_tick(res.t_us, end_us, on_progress, self._last_tick)
                if done is not None:
                    return done
            if self.command != command:  # undo the ticks after this frame, step again
                sim.restore(base)
                pool.extend(a.snap for a in self._ahead if a.snap is not None)
                self._ahead.clear()
                self._ready.clear()
                self._epoch += 1
                self.timers.rollbacks += 1
                frames.rewind(self._epoch, index + 1)
            self._step_ahead(pool, min(next_t, end_us))
            ahead = self._ahead
            while ahead and ahead[0].t_us <= next_t:
                a = ahead.popleft()
                self._commit(a.rec)  # raises what stepping raised, if it did
                if a.t_us == next_t:
                    pool.append(base)
                    base = a.snap
                    break
                pool.append(a.snap)
                done = self._after_tick(a.t_us, end_us, on_progress, a.rec.tick)
                if done is not None:
                    return done
            self._step_ahead(pool, min(next_t + reach, end_us))
            index += 1

    def _pump(self, block: bool = False) -> None:
        """Take the worker's replies that arrived (with ``block``, wait for one)."""
        self._ready.extend(self.frames.replies(self._epoch, block))

    # --- ticks ------------------------------------------------------------------------------
    def _step(self) -> _TickRecord:
        """One tick under the current command, not yet logged."""
        sim = self.sim
        start = time.perf_counter()
        try:
            tick = sim.step(self.command)
        except Exception as e:  # raised when (if) that tick is logged
            return _TickRecord(None, None, None, e)
        finally:
            self.timers.physics += time.perf_counter() - start
        gt = body = None
        if sim.state.tick % self.rc.ground_truth_every == 0:
            gt, body = sim.ground_truth, sim.body_pos
        return _TickRecord(tick, gt, body, None)

    def _step_ahead(self, pool: list, t_us: int) -> None:
        """Step up to ``t_us``, keeping each tick, with a snapshot of the state after it, in
        ``self._ahead``, and publish the ticks' states to the worker (one message)."""
        sim, ahead = self.sim, self._ahead
        if ahead and ahead[-1].rec.error is not None:
            return
        ticks, qpos = [], []
        while sim.t_us < t_us:
            rec = self._step()
            if rec.error is not None:  # the tick that failed
                ahead.append(_Ahead(sim.t_us + sim.config.tick_us, rec, None))
                break
            ahead.append(_Ahead(sim.t_us, rec, sim.snapshot_into(pool.pop() if pool else None)))
            ticks.append(sim.t_us)
            qpos.append(sim.kinematics_state)
        self.frames.publish(self._epoch, ticks, qpos)

    def _commit(self, rec: _TickRecord) -> None:
        if rec.error is not None:
            raise rec.error
        tick = rec.tick
        theta = self.head.update(tick.head_yaw, self.sim.config.tick_us * 1e-6)
        self._log_tick(tick, theta, rec)
        self.t_us = tick.t_us
        self._last_tick = tick

    def _after_tick(self, t_us: int, end_us: int, on_progress, tick) -> tuple[str, str] | None:
        """The checks after a logged tick (and its frame): outcome, time limit, flush."""
        outcome = self._outcome(tick)
        if outcome is not None or t_us >= end_us:
            self.flush()
            return outcome or ("timeout", "time limit")
        if t_us - self._last_flush_t >= self.rc.event_flush_us:
            self.flush()
            if on_progress is not None:
                on_progress(t_us, self.n_events)
        return None

    # --- one frame ------------------------------------------------------------------------
    def _collect(self):
        """The next frame: from the worker's replies (waiting for one), or rendered here."""
        if not self.frames.is_async:
            return self.frames.result(self._epoch)
        if not self._ready:
            self._pump()
        if not self._ready:
            start = time.perf_counter()
            self._pump(block=True)
            self.timers.wait += time.perf_counter() - start
        return self._ready.popleft()

    def _frame_events(self, res) -> None:
        """Perceive a frame's events."""
        events = res.events
        self.timers.render += res.render_s
        self.timers.frames += 1
        self.timers.emulate += res.emulate_s
        self._pending_events.append(events)
        self.n_events += len(events)
        self._perceive(events, res.t_us)

    def _head_samples(self) -> np.ndarray:
        """Head-angle samples since the last frame and the one before (what control needs)."""
        return np.array(self._pending_head[-64:], dtype=_HEAD_DTYPE)

    def _write_online(self, out: dict[str, np.ndarray]) -> None:
        """Keep the stages' new rows for the next :meth:`flush` (one block per group then:
        the writer's cost is per block, not per row)."""
        for group, rows in out.items():
            if len(rows):
                self._pending_online.setdefault(group, []).append(rows)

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
    def _log_tick(self, tick, theta: float, rec: _TickRecord) -> None:
        self._pending_head.append((tick.t_us, theta))
        r = self._robot
        r["t"].append(tick.t_us)
        r["joint_pos"].append(tick.joint_pos)
        r["joint_target"].append(tick.joint_target)
        r["head_angle"].append(theta)
        r["command"].append(tick.command)
        if rec.gt is not None:
            gt = rec.gt
            g = self._truth
            g["t"].append(tick.t_us)
            g["camera_pos"].append(tick.camera_pos)
            g["camera_quat"].append(tick.camera_quat)
            g["body_pos"].append(rec.body_pos)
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
        for group, parts in self._pending_online.items():
            rows = np.concatenate(parts)
            self.writer.append_group(online(group), **{k: rows[k] for k in rows.dtype.names})
        self._pending_online = {}
        for group, cols in ((ROBOT, self._robot), (GROUND_TRUTH, self._truth)):
            if cols["t"]:
                self.writer.append_group(group, **{k: np.asarray(v, _COLUMN_DTYPES[k])
                                                   for k, v in cols.items()})
                for v in cols.values():
                    v.clear()
        self._last_flush_t = self.t_us
        self.timers.io += time.perf_counter() - start

    def _outcome(self, tick) -> tuple[str, str] | None:
        """``reached`` once the camera came within ``reach_distance_m`` of the target's axis
        where the target was at that moment (the ground truth's distance, which follows a
        moving pole), ``failed`` if the simulation diverged or the head left the floor."""
        if self.last_distance <= self.rc.reach_distance_m:  # False while NaN
            return "reached", ""
        pos = tick.camera_pos
        if not np.isfinite(pos).all():
            return "failed", "simulation diverged"
        if pos[2] > 0.5 or pos[2] < -0.05:
            return "failed", f"the head left the floor (z = {pos[2]:.3f} m)"
        return None

    def finish(self) -> None:
        """Flush the perception chain's last slot into ``/online``."""
        head = self._head_samples()
        self._write_online(self.perception.finish(head_t_us=head["t"],
                                                  head_angle_rad=head["a"]))
        self.flush()


def _sigterm(signum, frame):
    raise Interrupted()


def record(config: RecordConfig, out, *, sets=(), force: bool = False,
           progress: bool | None = None, workers: int | None = None) -> RecordResult:
    """Record one closed-loop run into ``out`` (schema 1) and say how it ended.

    Ctrl-C and SIGTERM stop the run and keep the file under ``out`` with ``complete=False``
    (before the run starts they leave nothing); any error leaves nothing; a SIGKILL leaves
    ``out.partial``, readable up to its last flush (≤ 1 s lost). ``workers``: 2 renders in
    a second process, 1 in this one, None (default) picks 2 on a machine with two CPUs or
    more (:func:`default_workers`); the file is the same either way.
    """
    configs = resolve_configs(config, sets)
    calibration = calibrate(configs["sim"], duration_s=config.calibration_s)
    configs = apply_calibration(configs, calibration, sets)
    # scene, physics, renderer: if they fail, no file exists
    loop = ClosedLoop(configs, None, workers=workers)
    try:
        loop.writer = writer = RecordingWriter(out, width=128, height=128, source="sim",
                                               t_offset=0, force=force,
                                               config=_config_json(configs))
        try:
            _write_static(writer, loop, calibration)
            return _run(loop, config, progress)
        except BaseException:
            writer.discard()  # a no-op once the file is closed under its name
            raise
    finally:
        loop.close()


def _run(loop: ClosedLoop, config: RecordConfig, progress: bool | None) -> RecordResult:
    """Drive ``loop`` to an outcome (Ctrl-C/SIGTERM end it as ``interrupted``), then close."""
    from tqdm import tqdm

    writer = loop.writer
    main = threading.current_thread() is threading.main_thread()  # a Dask task is not
    previous = signal.signal(signal.SIGTERM, _sigterm) if main else None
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
        interrupt.pending = False  # handled here: the file is kept, with complete=False
        loop.flush()
        outcome, reason = "failed", "interrupted"
    finally:
        bar.close()
        if main:
            signal.signal(signal.SIGTERM, previous)
    writer.set_attrs("/", outcome=outcome, outcome_reason=reason,
                     timers=_json(dataclasses.asdict(loop.timers)))
    path = writer.close(complete=complete)
    return RecordResult(path, outcome, loop.t_us / 1e6,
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
    writer.set_attrs(SCENE, **{SCENE_ATTR: loop.scene.to_json()}, name=loop.rc.scene)
    # what made the online poles: module, class, version, params (docs/benchmark.md)
    writer.set_attrs("/", detector=json.dumps(loop.perception.detector_provenance,
                                              sort_keys=True))
    scalars = {k: v for k, v in calibration.items() if not isinstance(v, list)}
    writer.set_attrs(online(HEADMOTION), **scalars)
    writer.append_group(online(HEADMOTION), t=np.asarray(calibration["t"], np.int64),
                        lateral=np.asarray(calibration["lateral"], np.float64))
    for group in loop.perception.groups:  # empty groups exist even if nothing was detected
        for name, dt in GROUP_DTYPES[group].fields.items():
            writer.append_group(online(group), **{name: np.empty(0, dt[0])})
