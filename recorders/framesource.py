"""Frames for the closed loop: render, emulate the DVS and pick the next frame's time.

The closed loop (:mod:`recorders.loop`) asks for frame ``i`` at a tick of its choosing and
gets back the frame's DVS events and the tick of frame ``i + 1``, chosen by ESIM's adaptive
clock (:class:`FrameClock`) from the frame itself. Two sources do this:

- :class:`LocalFrames` renders and emulates at once, in this process;
- :class:`WorkerFrames` does it in a child process, so that rendering (on a machine without
  a GPU, Mesa's software rasteriser: a third to a half of the loop) and the emulator run
  while the loop runs perception and steps physics. The loop steps ahead of perception and
  sends the states of the ticks it stepped; the worker renders the ticks its clock picks and
  sends back their events and the next frame's tick. When perception changes the command,
  the loop steps again from the frame that changed it and starts a new *epoch*; the worker
  then returns its emulator and clock to where they were before the next frame. The events,
  and so the recording, are those of :class:`LocalFrames`, bit for bit (tested).
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import struct
import time
import warnings
from dataclasses import dataclass

import numpy as np

from eventkit.events import EVENT_DTYPE
from recorders.dvs_frames import next_step_us, percentile


class FrameClock:
    """ESIM's adaptive frame clock of the recorder (docs/recorder.md).

    After each frame the next interval is chosen so that the given percentile of the pixels'
    lin-log change stays near ``max_log_change`` (:func:`recorders.dvs.next_step_us`),
    between one control tick and ``max_frame_us``, in whole ticks.
    """

    def __init__(self, *, tick_us: int, max_frame_us: int, max_log_change: float,
                 change_percentile: float):
        self.tick_us, self.max_frame_us = int(tick_us), int(max_frame_us)
        self.max_log_change, self.change_percentile = max_log_change, change_percentile
        self.prev: np.ndarray | None = None
        self.prev_t = 0

    def next(self, log_frame: np.ndarray, t_us: int) -> int:
        """Take the frame at ``t_us`` (its lin-log intensity); return the next frame's time."""
        tick_us = self.tick_us
        if self.prev is None:
            dt = tick_us
        else:
            diff = np.abs(log_frame - self.prev).ravel()
            change = percentile(diff, self.change_percentile)
            dt = next_step_us(change, max(t_us - self.prev_t, tick_us),
                              max_change=self.max_log_change, min_dt_us=tick_us,
                              max_dt_us=self.max_frame_us)
        self.prev, self.prev_t = log_frame, t_us
        return t_us + max(tick_us, dt // tick_us * tick_us)

    def snapshot(self) -> tuple:
        return self.prev, self.prev_t

    def restore(self, snap: tuple) -> None:
        self.prev, self.prev_t = snap


@dataclass(frozen=True)
class FrameResult:
    """A frame's events and what came with them."""

    epoch: int
    index: int
    t_us: int
    events: np.ndarray
    """The DVS events since the previous frame (``EVENT_DTYPE``)."""
    next_t_us: int
    """Time of the next frame (the frame clock's choice)."""
    render_s: float
    """Wall time of the rendering, s."""
    emulate_s: float
    """Wall time of the emulator and the frame clock, s."""


def _one_frame(renderer, dvs, clock: FrameClock, data, t_us: int):
    """Render, emulate, clock: ``(events, next_t, render_s, emulate_s)``."""
    start = time.perf_counter()
    frame = renderer.render(data)
    mid = time.perf_counter()
    events = dvs.process(frame, t_us)
    next_t = clock.next(dvs.input_log_intensity, t_us)  # the emulator's lin-log of it
    return events, next_t, mid - start, time.perf_counter() - mid


class LocalFrames:
    """Render and emulate in this process, at once (``submit``, then ``result``)."""

    is_async = False

    def __init__(self, renderer, dvs, clock: FrameClock):
        self.renderer, self.dvs, self.clock = renderer, dvs, clock
        self._result: FrameResult | None = None

    def submit(self, epoch: int, index: int, t_us: int, data) -> None:
        self._result = FrameResult(epoch, index, t_us,
                                   *_one_frame(self.renderer, self.dvs, self.clock, data,
                                               t_us))

    def result(self, epoch: int) -> FrameResult:
        out, self._result = self._result, None
        return out

    def close(self) -> None:
        close = getattr(self.renderer, "close", None)
        if close is not None:
            close()


_MSG = struct.Struct("<qqq")  # kind (0 states, 1 stop, 2 rewind), epoch, count or index
_REPLY = struct.Struct("<qqqqqdd")  # kind (0 frame), epoch, index, t_us, next_t, render, emulate
_STATE, _STOP, _REWIND = 0, 1, 2
_HISTORY = 64
"""Frames the worker can go back (it runs at most ``LOOKAHEAD_FRAMES`` longest frame
intervals of ticks ahead of the loop's perception, a frame every tick at most)."""


class WorkerError(RuntimeError):
    """The render process failed (its message is the worker's error)."""


class WorkerFrames:
    """Render and emulate in a child process (``spawn``: a fresh interpreter, its own
    OpenGL context), on a stream of states.

    The loop publishes the states of the ticks it steps, a batch per stepping
    (:meth:`publish`: the joint configuration each tick's kinematics are computed at and,
    where the scene has moving poles, their mocap positions: :attr:`SnakeSim.kinematics_state`);
    the worker renders the ticks its frame clock picks as
    soon as their states are there, computing the kinematics itself (``mj_kinematics``,
    ``mj_comPos``, ``mj_camlight``: what ``mj_step`` computed, the same numbers), and replies
    with each frame's events (:meth:`replies`). :meth:`rewind` starts a new epoch from frame
    ``index``: the worker forgets the states it holds, returns its emulator and clock to
    where they were before that frame and renders it again from the states published next.
    (About one message per frame each way: on this project's VM a message that wakes the
    other process costs the sender about 0.1 ms, so states are not sent tick by tick.)

    Parameters
    ----------
    model : mujoco.MjModel
    kind : str
        Renderer kind for :func:`recorders.render.make_renderer` (made in the child).
    dvs : dict
        :class:`recorders.dvs.DVSEmulator`'s arguments (``config``, ``rng``: a Generator is
        copied).
    clock : dict
        :class:`FrameClock`'s keyword arguments.

    Raises
    ------
    recorders.render.RendererUnavailableError
        If the child could not make the renderer (its one-line message).
    """

    is_async = True

    def __init__(self, model, kind: str, dvs: dict, clock: dict):
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_worker_main, name="eventkit-render",
                                 args=(child, pickle.dumps(model), kind, dvs, clock),
                                 daemon=True)
        self._proc.start()
        child.close()
        try:
            status, message = pickle.loads(self._recv())
        except BaseException:
            self.close()
            raise
        if status == "error":
            self.close()
            from recorders.render import RendererUnavailableError

            raise RendererUnavailableError(message)
        if message:
            warnings.warn(message, RuntimeWarning, stacklevel=3)

    def _recv(self) -> bytes:
        try:
            while not self._conn.poll(0.2):  # a dead child's pipe may not report EOF
                if not self._proc.is_alive():
                    raise EOFError
            return self._conn.recv_bytes()
        except EOFError as e:
            self._proc.join(timeout=1)
            raise WorkerError(f"the render process ended unexpectedly (exit code "
                              f"{self._proc.exitcode})") from e

    def publish(self, epoch: int, t_us: list[int], qpos: list[np.ndarray]) -> None:
        """The states of ticks ``t_us`` (their :attr:`SnakeSim.kinematics_state`: joint
        configuration, then any mocap positions), in one message."""
        if not t_us:
            return
        self._conn.send_bytes(_MSG.pack(_STATE, epoch, len(t_us))
                              + np.asarray(t_us, np.int64).tobytes()
                              + np.ascontiguousarray(qpos, np.float64).tobytes())

    def rewind(self, epoch: int, index: int) -> None:
        """Frames from ``index`` on are to be made again, from the states of ``epoch``."""
        self._conn.send_bytes(_MSG.pack(_REWIND, epoch, index))

    def replies(self, epoch: int, block: bool = False) -> list[FrameResult]:
        """The frames of ``epoch`` that arrived (frames of older epochs are dropped); with
        ``block``, wait until there is at least one."""
        out = []
        while block and not out or self._conn.poll(0):
            msg = self._recv()
            kind, ep, index, t_us, next_t, render_s, emulate_s = _REPLY.unpack_from(msg)
            if kind != 0:
                raise WorkerError(pickle.loads(msg[_REPLY.size:]))
            if ep == epoch:
                events = np.frombuffer(msg, EVENT_DTYPE, offset=_REPLY.size).copy()
                out.append(FrameResult(ep, index, t_us, events, next_t, render_s, emulate_s))
        return out

    def close(self) -> None:
        """Stop the child (waits briefly, then terminates it)."""
        if getattr(self, "_proc", None) is None:
            return
        try:
            self._conn.send_bytes(_MSG.pack(_STOP, 0, 0))
            deadline = time.monotonic() + 5  # drain: the child may be blocked sending
            while self._proc.is_alive() and time.monotonic() < deadline:
                if self._conn.poll(0.05):
                    self._conn.recv_bytes()
        except (OSError, ValueError, EOFError):
            pass
        self._proc.join(timeout=1)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=5)
        self._conn.close()
        self._proc = None


def _worker_main(conn, model_bytes: bytes, kind: str, dvs_args: dict,
                 clock_args: dict) -> None:
    """The render process: frames of the published states, until told to stop or orphaned."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops us
    os.environ.setdefault("MUJOCO_GL", "egl")
    # Mesa's llvmpipe rasterises in this thread: its own threads would compete with the
    # parent for the cores, and a 128 x 128 frame is only four of its 64 x 64 tiles
    os.environ.setdefault("LP_NUM_THREADS", "0")
    try:
        from recorders.dvs import DVSEmulator
        from recorders.render import make_renderer
        from recorders.snake import mujoco

        model = pickle.loads(model_bytes)
        data = mujoco.MjData(model)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            renderer = make_renderer(model, kind)
        note = "; ".join(str(w.message) for w in caught)
        dvs = DVSEmulator(**dvs_args)
        conn.send_bytes(pickle.dumps(("ok", note)))
    except Exception as e:
        conn.send_bytes(pickle.dumps(("error", str(e))))
        return
    clock = FrameClock(**clock_args)
    epoch, index, target = 0, 0, 0  # the next frame: its index and tick time
    states: dict[int, np.ndarray] = {}  # published states of this epoch, by tick time
    before: dict[int, tuple] = {0: (dvs.snapshot(), clock.snapshot(), 0)}
    try:
        while True:
            try:
                msg = conn.recv_bytes()
            except EOFError:
                return  # the parent is gone
            kind_, ep, value = _MSG.unpack_from(msg)
            if kind_ == _STOP:
                return
            if kind_ == _REWIND:
                epoch, index = ep, value
                snap_dvs, snap_clock, target = before[index]
                dvs.restore(snap_dvs)
                clock.restore(snap_clock)
                states.clear()
                continue
            if ep != epoch:
                continue  # states of an abandoned epoch
            ticks = np.frombuffer(msg, np.int64, count=value, offset=_MSG.size)
            qpos = np.frombuffer(msg, np.float64, offset=_MSG.size + 8 * value)
            for t, q in zip(ticks.tolist(), qpos.reshape(value, -1), strict=True):
                if t >= target:
                    states[t] = q
            while target in states:
                state = states.pop(target)
                data.qpos[:] = state[:model.nq]
                if model.nmocap:  # moving poles: where the physics step put them
                    data.mocap_pos[:] = state[model.nq:].reshape(model.nmocap, 3)
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
                mujoco.mj_camlight(model, data)
                events, next_t, render_s, emulate_s = _one_frame(renderer, dvs, clock, data,
                                                                 target)
                conn.send_bytes(_REPLY.pack(0, epoch, index, target, next_t, render_s,
                                            emulate_s)
                                + np.ascontiguousarray(events, EVENT_DTYPE).tobytes())
                index, target = index + 1, next_t
                for t in [t for t in states if t < target]:
                    del states[t]
                before.pop(index - _HISTORY, None)
                before[index] = (dvs.snapshot(), clock.snapshot(), target)
    except Exception as e:  # report, then end
        try:
            conn.send_bytes(_REPLY.pack(1, 0, 0, 0, 0, 0.0, 0.0) + pickle.dumps(
                f"render process: {type(e).__name__}: {e}"))
        except OSError:
            pass
