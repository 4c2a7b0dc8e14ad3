"""The DVS pixel emulator: intensity frames in, events out.

The pixel is v2e's (Hu, Liu & Delbruck, "v2e: From Video Frames to Realistic DVS Events",
CVPRW 2021): lin-log photoreceptor, intensity-dependent photoreceptor low-pass filter,
per-pixel ON/OFF threshold mismatch, a memorised reference log intensity per pixel,
refractory period, leak events and shot noise. Event *timing* is ESIM's (Rebecq, Gehrig &
Scaramuzza, "ESIM: an Open Event Camera Simulator", CoRL 2018): between two frames each
pixel's log intensity is interpolated linearly, and every threshold crossing gets its own
time on that line, so a pixel can fire several events per frame interval, each at the moment
the interpolated signal crossed (v2e spreads a frame's events evenly over the interval).

It is a plain library: no MuJoCo here. The recorder renders frames at adaptive times (see
:func:`max_log_change`) and feeds them to :class:`DVSEmulator`; any other frame source works
the same way.

The model, per pixel, between frames at ``t0`` and ``t1`` (µs):

- ``L(t)``: the low-passed lin-log intensity, linear from ``L(t0)`` to ``L(t1)``;
- ``D(t) = L(t) - ref(t)``: the change since the memorised reference. The leak makes the
  reference drift down at ``leak_rate * theta_on`` (ln units per second), so ``D`` is linear
  in ``t`` too, with slope ``(L(t1) - L(t0)) / (t1 - t0) + leak``;
- an ON event when ``D`` reaches ``+theta_on``, OFF when it reaches ``-theta_off``; shot
  noise adds Poisson events of random polarity;
- after every event the reference is the log intensity of that moment (``D = 0``). For
  ``refractory_us`` after it the pixel cannot fire: crossings and shot noise in that time
  are dropped, while ``D`` keeps following the input; if ``|D|`` is past a threshold when
  the period ends, the pixel fires one event at that moment. A fast ramp thus gives one
  event per refractory period, not one per threshold.

See ``docs/dvs.md`` for each parameter, its source and what differs from v2e and ESIM.

Examples
--------
>>> emu = DVSEmulator(DVSConfig.preset("clean"), width=2, height=1, rng=0)
>>> len(emu.process(np.array([[0.2, 0.2]]), 0))        # the first frame only initialises
0
>>> ev = emu.process(np.array([[0.2, 0.2 * np.exp(0.5)]]), 1000)
>>> ev["t"].tolist(), ev["x"].tolist(), ev["p"].tolist()  # crossings at 0.2 and 0.4 of 0.5
([400, 800], [1, 1], [1, 1])
"""


from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from eventkit.errors import ConfigError, EventkitError
from eventkit.events import EVENT_DTYPE, empty_events
from recorders._dvs_pixels import _pixel_events_kernel, _pixel_events_python
from recorders.dvs_config import PRESETS, DVSConfig
from recorders.dvs_frames import (
    _INTENSITY_OFFSET_DN,
    DN_MAX,
    LUMA_WEIGHTS,
    MAX_LOG_CHANGE,
    _check_time,
    _frame_to_dn,
    _lin_log,
    log_intensity,
    max_log_change,
    next_step_us,
    percentile,
)

__all__ = [
    "DVSConfig",
    "DVSState",
    "DVSEmulator",
    "PRESETS",
    "LUMA_WEIGHTS",
    "MAX_LOG_CHANGE",
    "log_intensity",
    "max_log_change",
    "next_step_us",
    "percentile",
    "bench",
]


@dataclass
class DVSState:
    """Everything :class:`DVSEmulator` remembers between frames (plain NumPy, picklable).

    All arrays are ``(height, width)`` float64, C-contiguous, row ``y``, column ``x``.

    Attributes
    ----------
    theta_on, theta_off : ndarray
        Each pixel's ON and OFF threshold, ln units (drawn once, at :meth:`DVSEmulator.reset`).
    leak_rate_hz : ndarray
        Each pixel's leak-event rate, Hz (0 where the leak is off).
    delta : ndarray
        ``D = L - ref`` at ``t_prev``: the log-intensity change since the memorised
        reference; in ``(-theta_off, theta_on)`` except in a refractory period.
    blind_until : ndarray
        End of each pixel's refractory period, µs (absolute, real-valued; ``-inf`` if it
        never fired).
    log_intensity : ndarray or None
        The low-passed lin-log intensity ``L`` at ``t_prev``; None before the first frame.
    rng : numpy.random.Generator
        Source of the shot noise (the mismatch and the initial references are drawn at
        reset).
    t_prev : int or None
        Time of the last frame, µs; None before the first frame.
    n_frames, n_events : int
        Frames and events so far.
    """

    theta_on: np.ndarray
    theta_off: np.ndarray
    leak_rate_hz: np.ndarray
    delta: np.ndarray
    blind_until: np.ndarray
    rng: np.random.Generator
    log_intensity: np.ndarray | None = None
    t_prev: int | None = None
    n_frames: int = 0
    n_events: int = 0

    @property
    def reference(self) -> np.ndarray | None:
        """The memorised reference log intensity ``L - D`` at ``t_prev`` (a new array)."""
        if self.log_intensity is None:
            return None
        return self.log_intensity - self.delta



# Empty and never written to; left writeable so that numba compiles one signature only.
_NO_SHOTS = (np.empty(0, np.int64), np.empty(0, np.float64), np.empty(0, np.uint8))


def _make_rng(rng) -> np.random.Generator:
    """A private generator: a copy of a Generator passed in, or one seeded from an int/None."""
    if isinstance(rng, np.random.Generator):
        return copy.deepcopy(rng)
    if rng is None or (not isinstance(rng, bool) and isinstance(rng, (int, np.integer))):
        try:
            return np.random.default_rng(rng)
        except ValueError as e:
            raise ConfigError(f"DVSEmulator: rng={rng!r} is not a valid seed: {e}") from e
    raise ConfigError(
        f"DVSEmulator: rng must be a numpy.random.Generator, an int seed or None, got {rng!r}"
    )


class DVSEmulator:
    """The DVS pixel array as a stage: one frame in, the events since the previous frame out.

    Parameters
    ----------
    config : DVSConfig, optional
        The pixel's parameters; v2e's defaults (the "realistic" preset) if omitted.
    width, height : int
        Sensor size, px (DVS128 by default).
    rng : numpy.random.Generator, int or None
        Source of the threshold and leak mismatch, the initial references and the shot
        noise. A Generator is copied, not consumed; :meth:`reset` starts again from the same
        copy, so ``reset()`` gives exactly what building anew gives, and the same seed and
        frames give bit-identical events.
    backend : {"numba", "python"}
        The compiled per-pixel loop, or its plain-Python reference (slow; for tests).

    Notes
    -----
    Events are :data:`~eventkit.events.EVENT_DTYPE` (``t`` µs, origin top-left, ``x`` right,
    ``y`` down, ``p`` 1 ON / 0 OFF), with ``t_prev < t <= t_us``, sorted by ``t``;
    equal times are ordered by ``y``, then ``x``, then in the order the pixel fired them.
    Random draws happen in a fixed order: at reset the ON thresholds, the OFF thresholds
    (if ``threshold_sigma > 0``), the leak-rate factors (if the leak is on and
    ``leak_rate_sigma_decades > 0``), the initial references (if
    ``random_initial_reference``); then per frame, if shot noise is on, the number of noise
    events, their pixels, times and polarities. The whole state is the picklable
    :class:`DVSState` in ``self.state``; ``process`` does not modify its input.

    Examples
    --------
    >>> emu = DVSEmulator(DVSConfig.preset("clean"), width=1, height=1)
    >>> frames = [np.array([[v]], dtype=np.uint8) for v in (100, 100, 160, 80)]
    >>> [emu.process(f, 1000 * k)["p"].tolist() for k, f in enumerate(frames)]
    [[], [], [1, 1], [0, 0, 0]]
    """

    def __init__(self, config: DVSConfig | None = None, *, width: int = 128,
                 height: int = 128, rng: np.random.Generator | int | None = None,
                 backend: Literal["numba", "python"] = "numba") -> None:
        self.config = DVSConfig() if config is None else config
        if not isinstance(self.config, DVSConfig):
            raise ConfigError(f"DVSEmulator: config must be a DVSConfig, got {config!r}")
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(f"DVSEmulator: {name} must be a positive integer, got {v!r}")
        if width > 65536 or height > 65536:
            raise ConfigError(f"DVSEmulator: sensor {width}x{height} exceeds 65536 px (uint16)")
        if backend not in ("numba", "python"):
            raise ConfigError(
                f"DVSEmulator: backend must be 'numba' or 'python', got {backend!r}"
            )
        self.width = int(width)
        self.height = int(height)
        self.backend = backend
        self._rng0 = _make_rng(rng)
        self.reset()

    def reset(self, first_frame: np.ndarray | None = None, t_us: int | None = None) -> None:
        """Return to the state of a freshly built emulator; optionally take a first frame.

        Parameters
        ----------
        first_frame : ndarray, optional
            If given (with ``t_us``), the pixels' log intensities and references are
            initialised from it, as the first :meth:`process` call would do.
        t_us : int, optional
            Time of ``first_frame``, µs.
        """
        cfg = self.config
        shape = (self.height, self.width)
        rng = copy.deepcopy(self._rng0)
        if cfg.threshold_sigma > 0:
            on = np.maximum(rng.normal(cfg.threshold_on, cfg.threshold_sigma, shape),
                            cfg.threshold_min)
            off = np.maximum(rng.normal(cfg.threshold_off, cfg.threshold_sigma, shape),
                             cfg.threshold_min)
        else:
            on = np.full(shape, float(cfg.threshold_on))
            off = np.full(shape, float(cfg.threshold_off))
        if cfg.leak_rate_hz > 0 and cfg.leak_rate_sigma_decades > 0:
            leak = cfg.leak_rate_hz * 10.0 ** (
                cfg.leak_rate_sigma_decades * rng.standard_normal(shape))
        else:
            leak = np.full(shape, float(cfg.leak_rate_hz))
        if cfg.random_initial_reference:
            delta = rng.random(shape) * on
        else:
            delta = np.zeros(shape)
        self.state = DVSState(
            theta_on=on, theta_off=off, leak_rate_hz=leak, delta=delta,
            blind_until=np.full(shape, -np.inf), rng=rng,
        )
        self._input_log = None
        if first_frame is not None or t_us is not None:
            if first_frame is None or t_us is None:
                raise EventkitError("DVSEmulator.reset: pass both first_frame and t_us, or "
                                    "neither")
            self.process(first_frame, t_us)

    def process(self, frame: np.ndarray, t_us: int) -> np.ndarray:
        """Feed the next frame; return the events since the previous one.

        Parameters
        ----------
        frame : (H, W) or (H, W, 3) ndarray
            Float intensities in [0, 1] (1.0 = white = 255 DN), uint8 (0-255), or RGB in
            either form (luma with :data:`LUMA_WEIGHTS`); ``H, W = height, width``.
        t_us : int
            The frame's time, µs; strictly later than the previous frame's.

        Returns
        -------
        events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
            Empty for the first frame (it only initialises the pixels). Otherwise events
            with ``t_prev < t <= t_us``, sorted as in the class Notes.

        Raises
        ------
        EventkitError
            If the frame's shape, dtype or values are invalid, or ``t_us`` is not an integer
            later than the previous frame's time.
        """
        where = "DVSEmulator.process"
        dn = _frame_to_dn(frame, self.width, self.height, where)
        t = _check_time(t_us, where)
        cfg = self.config
        st = self.state
        x = _lin_log(dn, float(cfg.lin_log_dn))
        self._input_log = x
        if st.t_prev is None:
            st.log_intensity = x
            st.t_prev = t
            st.n_frames = 1
            return empty_events()
        if t <= st.t_prev:
            raise EventkitError(
                f"{where}: frame time t_us={t} is not after the previous frame's "
                f"({st.t_prev} us); frame times must strictly increase"
            )
        dt = t - st.t_prev
        lp0 = st.log_intensity
        if cfg.cutoff_hz > 0:
            # First-order low-pass, exact for an input held over the interval; its speed
            # scales with intensity as in v2e: tau = 275 / ((DN + 20) * 2 pi cutoff).
            k = (dt * 1e-6) * (2.0 * math.pi * float(cfg.cutoff_hz)) / (DN_MAX + 20.0)
            eps = -np.expm1(-(dn + _INTENSITY_OFFSET_DN) * k)
            lp1 = lp0 + eps * (x - lp0)
        else:
            lp1 = x
        shot_pix, shot_t, shot_p = self._shot_noise(st.rng, dt)
        leak = (st.leak_rate_hz * st.theta_on * 1e-6).reshape(-1)
        delta = st.delta.reshape(-1)
        blind = st.blind_until.reshape(-1)
        fn = _pixel_events_kernel if self.backend == "numba" else _pixel_events_python
        ev_t, ev_pix, ev_p = fn(
            lp0.reshape(-1), lp1.reshape(-1), delta, blind, st.theta_on.reshape(-1),
            st.theta_off.reshape(-1), leak, st.t_prev, dt, int(cfg.refractory_us),
            shot_pix, shot_t, shot_p,
        )
        st.delta = delta.reshape(self.height, self.width)
        st.blind_until = blind.reshape(self.height, self.width)
        st.log_intensity = lp1
        st.t_prev = t
        st.n_frames += 1
        st.n_events += int(ev_t.shape[0])
        return self._pack(ev_t, ev_pix, ev_p)

    @property
    def input_log_intensity(self) -> np.ndarray | None:
        """(H, W) read-only float64: the lin-log intensity of the last frame processed, before
        the low-pass (:func:`log_intensity` of it, computed anyway; the recorder's frame clock
        uses it). None before the first frame."""
        if self._input_log is None:
            return None
        view = self._input_log.view()
        view.flags.writeable = False
        return view

    def snapshot(self) -> tuple:
        """The state now, cheaply, to :meth:`restore` later (a frame processed after it is
        then undone): copies of what :meth:`process` changes in place, the rest by
        reference."""
        st = self.state
        return (st.delta.copy(), st.blind_until.copy(), st.log_intensity,
                copy.deepcopy(st.rng.bit_generator.state), st.t_prev, st.n_frames,
                st.n_events, self._input_log)

    def restore(self, snap: tuple) -> None:
        """Return to a :meth:`snapshot` (of this emulator; the snapshot stays usable)."""
        st = self.state
        delta, blind, st.log_intensity, rng, st.t_prev, st.n_frames, st.n_events, \
            self._input_log = snap
        st.delta, st.blind_until = delta.copy(), blind.copy()
        st.rng.bit_generator.state = copy.deepcopy(rng)

    def finish(self) -> np.ndarray:
        """End of the stream: a frame's events are complete when it is processed, so none."""
        return empty_events()

    def _shot_noise(self, rng: np.random.Generator, dt_us: int):
        rate = float(self.config.shot_noise_rate_hz)
        if rate <= 0.0:
            return _NO_SHOTS
        npix = self.width * self.height
        n = int(rng.poisson(rate * npix * (dt_us * 1e-6)))
        if n == 0:
            return _NO_SHOTS
        pix = rng.integers(0, npix, size=n, dtype=np.int64)
        when = (1.0 - rng.random(n)) * float(dt_us)  # in (0, dt_us]
        pol = rng.integers(0, 2, size=n, dtype=np.uint8)
        order = np.lexsort((when, pix))
        return pix[order], when[order], pol[order]

    def _pack(self, ev_t: np.ndarray, ev_pix: np.ndarray, ev_p: np.ndarray) -> np.ndarray:
        order = np.argsort(ev_t, kind="stable")
        pix = ev_pix[order]
        events = np.empty(order.shape[0], dtype=EVENT_DTYPE)
        events["t"] = ev_t[order]
        events["x"] = pix % self.width
        events["y"] = pix // self.width
        events["p"] = ev_p[order]
        return events


# --- benchmark ------------------------------------------------------------------------------


def _bench_frames(size: int, n_distinct: int, period_px: float) -> list[np.ndarray]:
    """A drifting textured scene: ``n_distinct`` uint8 frames covering one spatial period.

    A sinusoidal checker texture (period ``period_px``) plus a bright vertical bar, moving
    right by ``period_px / n_distinct`` px per frame, so the sequence can be cycled.
    """
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    frames = []
    for k in range(n_distinct):
        s = period_px * k / n_distinct
        u = 2 * np.pi * (x - s) / period_px
        v = 2 * np.pi * y / period_px
        img = 0.45 + 0.25 * np.sin(u) * np.sin(v) + 0.2 * (np.cos(u) > 0.95)
        frames.append(np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8))
    return frames


def bench(n_frames: int = 2000, *, size: int = 128, frame_dt_us: int = 2000,
          seed: int = 0) -> list[dict]:
    """Time the emulator on ``size`` x ``size`` uint8 frames, both presets.

    The scene is a drifting checker texture with a bar (:func:`_bench_frames`, 0.32 px per
    frame, i.e. 160 px/s at the default 500 frames/s, about twice the head yaw's image
    speed), cycled. One frame is processed first so that compilation (or loading numba's
    cache) is not timed; then ``n_frames`` frames through one emulator, one thread.

    Returns
    -------
    rows : list of dict
        One per preset: ``benchmark`` ("dvs"), ``preset``, ``width``, ``height``,
        ``frames``, ``seconds``, ``frames_per_s``, ``us_per_frame``, ``events``,
        ``events_per_frame``, ``events_per_s`` (events produced per second of compute),
        ``events_per_sim_s`` (events per simulated second).
    """
    frames = _bench_frames(size, 200, 64.0)
    rows = []
    for preset in PRESETS:
        emu = DVSEmulator(DVSConfig.preset(preset), width=size, height=size, rng=seed)
        emu.process(frames[0], 0)
        emu.process(frames[1], frame_dt_us)  # compile / load the cache
        emu.reset()
        emu.process(frames[0], 0)
        n_ev = 0
        start = time.perf_counter()
        for k in range(1, n_frames + 1):
            n_ev += emu.process(frames[k % len(frames)], k * frame_dt_us).shape[0]
        seconds = time.perf_counter() - start
        rows.append({
            "benchmark": "dvs",
            "preset": preset,
            "width": size,
            "height": size,
            "frames": n_frames,
            "seconds": seconds,
            "frames_per_s": n_frames / seconds,
            "us_per_frame": 1e6 * seconds / n_frames,
            "events": n_ev,
            "events_per_frame": n_ev / n_frames,
            "events_per_s": n_ev / seconds,
            "events_per_sim_s": n_ev / (n_frames * frame_dt_us * 1e-6),
        })
    return rows
