"""Seeded synthetic event streams for tests, benchmarks and the pole-method comparison.

Every generator takes ``rng`` (a :class:`numpy.random.Generator`, an integer seed or ``None``)
and returns an event array of :data:`eventkit.events.EVENT_DTYPE` sorted by time (equal
timestamps allowed). The same seed gives the same stream.

- :func:`straight_edge`, :func:`pole_pair`, :func:`moving_edges_with_noise`: events drawn on
  lines (the Hough network's view of an edge);
- :func:`synthetic_events`: a scene of docs/algorithms.md's pole comparison
  (:mod:`pipelines.pole_comparison`): a dark pole of known width sweeping sideways
  (:class:`SweepConfig`, :func:`pole_events`, whose edges fire where they cross pixel
  centres), thin moving stripes that look like width-2 poles (:class:`SceneConfig`,
  :func:`stripe_events`) and uniform noise.

Notes
-----
Conventions are the project's: time in integer microseconds, pixels with the origin at the
top-left pixel, ``x`` to the right and ``y`` down, polarity 1 = ON (brighter), 0 = OFF.
Lines are given in the Hough network's parametrisation ``x sin(theta) + y cos(theta) = rho``
with ``theta`` in degrees, so ``theta = 90`` is the vertical line (column) ``x = rho`` and
``theta = 0`` the horizontal line (row) ``y = rho``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE, make_events

__all__ = ["straight_edge", "pole_pair", "moving_edges_with_noise", "line_pixels",
           "SceneConfig", "SweepConfig", "sweep_column", "edge_crossings", "pole_events",
           "stripe_events", "synthetic_events"]


def _rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    return np.random.default_rng(rng)


def _sorted_times(rng: np.random.Generator, n: int, duration_us: int, t0_us: int) -> np.ndarray:
    if duration_us <= 0:
        raise EventkitError(f"duration_us must be positive, got {duration_us}")
    return t0_us + np.sort(rng.integers(0, duration_us, size=n, dtype=np.int64))


def line_pixels(theta_deg: float, rho: float, *, width: int = 128, height: int = 128
                ) -> tuple[np.ndarray, np.ndarray]:
    """All pixels whose Hough distance at ``theta_deg`` rounds to ``rho``.

    A pixel ``(x, y)`` is on the line when ``floor(x sin(theta) + y cos(theta) + 0.5) == rho``,
    which is exactly the rule by which the Hough network maps it to the neuron
    ``(theta, rho)``.

    Parameters
    ----------
    theta_deg : float
        Normal angle of the line, degrees.
    rho : float
        Normal distance of the line from the top-left pixel, px (an integer for the network).
    width, height : int
        Sensor size, px.

    Returns
    -------
    x, y : (M,) int64 ndarray
        The pixels, in row-major order.

    Examples
    --------
    >>> x, y = line_pixels(90, 5, width=8, height=3)
    >>> x.tolist(), y.tolist()
    ([5, 5, 5], [0, 1, 2])
    """
    s = np.sin(np.deg2rad(np.float64(theta_deg)))
    c = np.cos(np.deg2rad(np.float64(theta_deg)))
    yy, xx = np.mgrid[0:height, 0:width]
    r = np.floor(xx.astype(np.float64) * s + yy.astype(np.float64) * c + 0.5)
    on = r == rho
    return xx[on].astype(np.int64), yy[on].astype(np.int64)


def straight_edge(
    theta_deg: float,
    rho: float,
    *,
    n_events: int,
    duration_us: int,
    polarity: int = 1,
    width: int = 128,
    height: int = 128,
    t0_us: int = 0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """A static edge: events at random pixels of the line ``x sin(theta) + y cos(theta) = rho``.

    Parameters
    ----------
    theta_deg : float
        Normal angle of the line, degrees (0 = horizontal row, 90 = vertical column).
    rho : float
        Normal distance from the top-left pixel, px.
    n_events : int
        Number of events.
    duration_us : int
        Time span, µs: timestamps are uniform integers in ``[t0_us, t0_us + duration_us)``,
        sorted.
    polarity : {1, 0}
        1 ON, 0 OFF, for every event.
    width, height : int
        Sensor size, px.
    t0_us : int
        Time of the stream's start, µs.
    rng : numpy.random.Generator, int or None
        Randomness; the same seed gives the same stream.

    Returns
    -------
    events : (n_events,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
        Every pixel satisfies ``floor(x sin(theta) + y cos(theta) + 0.5) == rho``, so the
        Hough network maps every event to the neuron ``(theta, rho)``.

    Raises
    ------
    EventkitError
        If the line does not cross the sensor.

    Examples
    --------
    >>> ev = straight_edge(90, 60, n_events=100, duration_us=1000, rng=0)
    >>> bool((ev["x"] == 60).all()), bool((ev["p"] == 1).all())
    (True, True)
    """
    gen = _rng(rng)
    xs, ys = line_pixels(theta_deg, rho, width=width, height=height)
    if xs.size == 0:
        raise EventkitError(
            f"straight_edge: the line theta={theta_deg} deg, rho={rho} px does not cross the "
            f"{width}x{height} sensor; choose rho inside it"
        )
    k = gen.integers(0, xs.size, size=n_events)
    t = _sorted_times(gen, n_events, duration_us, t0_us)
    return make_events(t, xs[k], ys[k], np.full(n_events, 1 if polarity else 0))


def _edge_points(gen: np.random.Generator, theta_deg: float, rho: np.ndarray,
                 width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One random pixel on each line ``x sin + y cos = rho[i]`` (real rho), and an in-sensor mask.

    The line is walked along its longer image extent: a random row for steep lines, a random
    column for flat ones, and the other coordinate is rounded to the nearest pixel.
    """
    s = np.sin(np.deg2rad(theta_deg))
    c = np.cos(np.deg2rad(theta_deg))
    n = rho.shape[0]
    if abs(s) >= abs(c):
        y = gen.integers(0, height, size=n)
        x = np.floor((rho - y * c) / s + 0.5).astype(np.int64)
    else:
        x = gen.integers(0, width, size=n)
        y = np.floor((rho - x * s) / c + 0.5).astype(np.int64)
    inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
    return x, y, inside


def pole_pair(
    column: float,
    pole_width: float,
    *,
    n_events: int,
    duration_us: int,
    velocity_px_s: float = 100.0,
    theta_deg: float = 90.0,
    dark_pole: bool = True,
    width: int = 128,
    height: int = 128,
    t0_us: int = 0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """A pole moving sideways: two parallel edges of opposite polarity.

    This is what a DVS sees of a dark, textureless pole in front of a bright background while
    the camera swings sideways: the pole's two boundaries are lines with the same normal angle,
    ``pole_width`` px apart, and the pole moves along their normal at ``velocity_px_s``. For a
    dark pole moving toward larger ``rho`` (to the right when ``theta_deg = 90``) the trailing
    edge (smaller rho) turns dark to bright and gives ON events, the leading edge gives OFF;
    moving the other way, or a bright pole, swaps them. Each event lies on one of the two edges
    (chosen with equal probability) at its own time.

    Parameters
    ----------
    column : float
        Column (px from the left edge) where the pole's centre line crosses row 64 at the
        stream's start: the ``l`` of the pole detector.
    pole_width : float
        Distance between the two edges along their normal, px (``|rho_1 - rho_2|``).
    n_events : int
        Number of events (those that would fall outside the sensor are redrawn).
    duration_us : int
        Time span, µs; timestamps are uniform in ``[t0_us, t0_us + duration_us)``, sorted.
    velocity_px_s : float
        Sideways speed along the edges' normal, px/s; the sign gives the direction
        (``>= 0``: toward larger rho).
    theta_deg : float
        Normal angle of both edges, degrees; 90 is an upright pole.
    dark_pole : bool
        Dark pole on a bright background (True) or the reverse.
    width, height : int
        Sensor size, px.
    t0_us : int
        Start time, µs.
    rng : numpy.random.Generator, int or None
        Randomness; the same seed gives the same stream.

    Returns
    -------
    events : (n_events,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`

    Examples
    --------
    >>> ev = pole_pair(64, 10, n_events=200, duration_us=10_000, velocity_px_s=0, rng=1)
    >>> sorted(set(ev["x"].tolist())), sorted(set(ev["p"].tolist()))
    ([59, 69], [0, 1])
    >>> bool((ev["p"][ev["x"] == 59] == 1).all())
    True
    """
    gen = _rng(rng)
    s = np.sin(np.deg2rad(theta_deg))
    c = np.cos(np.deg2rad(theta_deg))
    rho_centre = column * s + 64.0 * c
    forward = velocity_px_s >= 0
    # Polarity of the trailing (smaller-rho when moving forward) edge: ON for a dark pole.
    low_on = forward == bool(dark_pole)
    t = _sorted_times(gen, n_events, duration_us, t0_us)
    x = np.empty(n_events, np.int64)
    y = np.empty(n_events, np.int64)
    p = np.empty(n_events, np.uint8)
    todo = np.arange(n_events)
    for _ in range(1000):
        if todo.size == 0:
            break
        high = gen.random(todo.size) < 0.5
        centre = rho_centre + velocity_px_s * (t[todo] - t0_us) * 1e-6
        rho = centre + np.where(high, 0.5, -0.5) * pole_width
        xi, yi, inside = _edge_points(gen, theta_deg, rho, width, height)
        done = todo[inside]
        x[done], y[done] = xi[inside], yi[inside]
        p[done] = np.where(high[inside], not low_on, low_on)
        todo = todo[~inside]
    if todo.size:
        raise EventkitError(
            f"pole_pair: the pole (column {column}, width {pole_width}, theta {theta_deg}) "
            f"leaves the {width}x{height} sensor; shorten duration_us or slow it down"
        )
    return make_events(t, x, y, p)


def moving_edges_with_noise(
    n_events: int,
    *,
    noise_fraction: float = 0.1,
    n_edges: int = 6,
    rate_hz: float = 300_000.0,
    width: int = 128,
    height: int = 128,
    t0_us: int = 0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Several edges swinging sideways, plus uniform background noise: a DVS128-like stream.

    Each edge is a straight line with a random normal angle and contrast sign that oscillates
    along its normal, ``rho(t) = rho_mid + A sin(2 pi f t + phi)``, as image features do while
    the snake robot's head swings (A 10-40 px, f 0.2-0.6 Hz: the paper's head swing is
    0.32 Hz). An edge's event polarity is ON when its contrast sign times its current velocity
    is positive, OFF otherwise. A fraction ``noise_fraction`` of the events are noise: uniform
    random pixels and polarities.

    Parameters
    ----------
    n_events : int
        Number of events in all.
    noise_fraction : float
        Fraction of noise events, in [0, 1].
    n_edges : int
        Number of edges (events are shared among them equally).
    rate_hz : float
        Mean event rate, events/s; the stream lasts ``n_events / rate_hz`` s. The default,
        300 kev/s, is of the order our emulator gives for a textured scene (about 210 kev/s).
    width, height : int
        Sensor size, px.
    t0_us : int
        Start time, µs.
    rng : numpy.random.Generator, int or None
        Randomness; the same seed gives the same stream.

    Returns
    -------
    events : (n_events,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`

    Examples
    --------
    >>> ev = moving_edges_with_noise(1000, rng=0)
    >>> ev.shape, bool((ev["t"][1:] >= ev["t"][:-1]).all())
    ((1000,), True)
    """
    if not 0.0 <= noise_fraction <= 1.0:
        raise EventkitError(f"noise_fraction must lie in [0, 1], got {noise_fraction}")
    if n_edges < 1:
        raise EventkitError(f"n_edges must be at least 1, got {n_edges}")
    gen = _rng(rng)
    duration_us = max(1, int(round(n_events / rate_hz * 1e6)))
    t = _sorted_times(gen, n_events, duration_us, t0_us)
    x = np.empty(n_events, np.int64)
    y = np.empty(n_events, np.int64)
    p = np.empty(n_events, np.uint8)
    noise = gen.random(n_events) < noise_fraction
    k = np.flatnonzero(noise)
    x[k] = gen.integers(0, width, size=k.size)
    y[k] = gen.integers(0, height, size=k.size)
    p[k] = gen.integers(0, 2, size=k.size)
    edge_of = gen.integers(0, n_edges, size=n_events)
    diag = float(np.hypot(width, height))
    for e in range(n_edges):
        theta = float(gen.uniform(0.0, 180.0))
        amp = float(gen.uniform(10.0, 40.0))
        freq = float(gen.uniform(0.2, 0.6))
        phase = float(gen.uniform(0.0, 2 * np.pi))
        contrast = 1 if gen.random() < 0.5 else -1
        # A centre whose line crosses the sensor's middle region.
        s, c = np.sin(np.deg2rad(theta)), np.cos(np.deg2rad(theta))
        mid = (width / 2) * s + (height / 2) * c
        rho_mid = mid + float(gen.uniform(-0.2, 0.2)) * diag
        todo = np.flatnonzero(~noise & (edge_of == e))
        for _ in range(50):
            if todo.size == 0:
                break
            ts = (t[todo] - t0_us) * 1e-6
            arg = 2 * np.pi * freq * ts + phase
            rho = rho_mid + amp * np.sin(arg)
            xi, yi, inside = _edge_points(gen, theta, rho, width, height)
            done = todo[inside]
            x[done], y[done] = xi[inside], yi[inside]
            p[done] = (contrast * np.cos(arg[inside])) > 0
            # Events that fall off the sensor are redrawn at another point of the same line,
            # or, where the line has left the sensor entirely, become noise.
            todo = todo[~inside]
        if todo.size:
            x[todo] = gen.integers(0, width, size=todo.size)
            y[todo] = gen.integers(0, height, size=todo.size)
            p[todo] = gen.integers(0, 2, size=todo.size)
    out = np.empty(n_events, dtype=EVENT_DTYPE)
    out["t"], out["x"], out["y"], out["p"] = t, x, y, p
    return out


# --- the pole comparison's scenes --------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """A synthetic clutter scene around the sweeping pole (:func:`synthetic_events`)."""

    stripes_per_s: float
    """Mean number of stripes appearing per second (Poisson)."""
    noise_hz: float
    """Uniform noise events per second, whole sensor."""
    pole_rows: tuple[int, int] = (0, 128)
    """Rows ``[a, b)`` the pole covers (``(0, 70)``: a pole ending at the horizon, 2.5 m)."""
    stripe_length_px: tuple[float, float] = (20.0, 120.0)
    """Range of a stripe's length along itself, px (uniform)."""
    stripe_fill: tuple[float, float] = (0.3, 0.9)
    """Range of the fraction of a stripe's pixels that give events (texture), uniform."""
    stripe_min_row: int = 0
    """Stripes give events only at rows >= this (66: floor texture below the horizon)."""
    stripe_width_px: tuple[float, float] = (1.0, 3.0)
    """Range of a stripe's width, px (uniform)."""
    stripe_speed_px_s: tuple[float, float] = (20.0, 80.0)
    """Range of a stripe's speed along its normal, px/s (uniform, random sign)."""
    stripe_life_s: tuple[float, float] = (0.2, 1.0)
    """Range of how long a stripe moves, s (uniform)."""


@dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """The pole's sideways sweep and how its edges make events."""

    duration_s: float = 4.0
    """Length of one synthetic case, s."""
    centre_px: float = 64.0
    """Mean column of the pole's centre, px."""
    amplitude_px: float = 35.0
    """Amplitude of the sinusoidal sweep, px (up to 70 px/s at 0.32 Hz)."""
    frequency_hz: float = 0.32
    """Sweep frequency, Hz (the paper's head swing)."""
    step_us: int = 250
    """Time step at which the edges' positions are sampled, µs."""
    events_per_crossing: int = 2
    """Events each pixel of an edge gives when the edge crosses its centre."""
    drop: float = 0.2
    """Probability that a pixel gives no events at a crossing."""
    jitter_us: float = 500.0
    """Mean of the exponential delay of every event, µs."""
    profile: str = "sine"
    """``sine`` (the head swing above) or ``accelerating``: from rest to ``peak_speed_px_s``
    within ``ramp_s``, back to rest within ``ramp_s``, and the same the other way, over and
    over (a hand-held object swept to and fro on a DVS128)."""
    peak_speed_px_s: float = 300.0
    """``accelerating``: the peak speed, px/s."""
    ramp_s: float = 0.3
    """``accelerating``: time from rest to the peak speed, s (acceleration 1000 px/s²)."""


def sweep_column(t_us, sweep: SweepConfig):
    """The pole's true centre column at times ``t_us``.

    Parameters
    ----------
    t_us : float or ndarray
        Times, µs.
    sweep : SweepConfig

    Returns
    -------
    column : float or ndarray
        ``centre + amplitude·sin(2π·f·t)``, px.

    Examples
    --------
    >>> float(sweep_column(0, SweepConfig()))
    64.0
    """
    t_s = np.asarray(t_us, np.float64) * 1e-6
    if sweep.profile == "accelerating":
        # a triangle wave of velocity: u in [0, 4) ramps; its integral P runs 0 -> 1 -> 0
        span = sweep.peak_speed_px_s * sweep.ramp_s
        u = np.mod(t_s / sweep.ramp_s, 4.0)
        half = np.where(u < 2, u, u - 2)
        p = np.where(half < 1, half ** 2 / 2, 1 - (2 - half) ** 2 / 2)
        return sweep.centre_px - span / 2 + span * np.where(u < 2, p, 1 - p)
    phase = 2 * np.pi * sweep.frequency_hz * t_s
    return sweep.centre_px + sweep.amplitude_px * np.sin(phase)


def edge_crossings(t_us: np.ndarray, position: np.ndarray):
    """When a vertical edge sampled at ``t_us`` crosses pixel centres (integer columns).

    Parameters
    ----------
    t_us, position : (N,) float ndarray
        Sample times (µs) and the edge's column there (px); it must move less than 1 px per
        sample.

    Returns
    -------
    t : (M,) float ndarray
        Crossing times, µs (linear interpolation between samples).
    column : (M,) int64 ndarray
        The pixel column crossed.
    increasing : (M,) bool ndarray
        Whether the edge was moving to the right.

    Examples
    --------
    >>> t, c, up = edge_crossings(np.array([0.0, 10.0, 20.0]), np.array([0.5, 1.5, 0.5]))
    >>> t.tolist(), c.tolist(), up.tolist()
    ([5.0, 15.0], [1, 1], [True, False])
    """
    cell = np.floor(position)
    if np.any(np.abs(np.diff(cell)) > 1):
        raise ValueError("edge_crossings: the edge moves 1 px or more per sample; sample finer")
    k = np.flatnonzero(cell[1:] != cell[:-1])
    column = np.maximum(cell[k], cell[k + 1])
    frac = (column - position[k]) / (position[k + 1] - position[k])
    t = t_us[k] + frac * (t_us[k + 1] - t_us[k])
    return t, column.astype(np.int64), position[k + 1] > position[k]


def _edge_events(t_us, position, rows, on_when_increasing, sweep, rng):
    """(t, x, y, p) columns of one moving vertical edge over ``rows``."""
    t, col, up = edge_crossings(t_us, position)
    inside = (col >= 0) & (col < 128)
    t, col, up = t[inside], col[inside], up[inside]
    c, r = np.nonzero(rng.random((t.size, rows.size)) >= sweep.drop)
    c, r = np.repeat(c, sweep.events_per_crossing), np.repeat(r, sweep.events_per_crossing)
    return (t[c] + rng.exponential(sweep.jitter_us, c.size), col[c], rows[r],
            up[c] == on_when_increasing)


def pole_events(width_px: float, scene: SceneConfig, sweep: SweepConfig, rng):
    """Event columns of the dark pole's two edges on the 128 × 128 sensor.

    When the dark pole moves right its trailing (left) edge turns pixels brighter (ON) and
    its leading edge darker (OFF); moving left, the reverse (as
    :func:`pole_pair`).

    Parameters
    ----------
    width_px : float
        Distance between the edges, px.
    scene : SceneConfig
        Its ``pole_rows`` are the rows the pole covers.
    sweep : SweepConfig
    rng : numpy.random.Generator

    Returns
    -------
    t, x, y, p : (N,) ndarray
        Unsorted float times (µs), columns, rows and polarities (True = ON).
    """
    t = np.arange(0, sweep.duration_s * 1e6 + sweep.step_us, sweep.step_us, np.float64)
    centre = sweep_column(t, sweep)
    rows = np.arange(*scene.pole_rows)
    left = _edge_events(t, centre - width_px / 2, rows, True, sweep, rng)
    right = _edge_events(t, centre + width_px / 2, rows, False, sweep, rng)
    return tuple(np.concatenate(pair) for pair in zip(left, right, strict=True))


def _one_stripe(scene: SceneConfig, duration_us: float, jitter_us: float, rng):
    """(t, x, y, p) of one dark stripe moving along its normal for a while."""
    yy, xx = (a.ravel() for a in np.mgrid[0:128, 0:128])
    th = np.deg2rad(rng.uniform(0, 180))
    d = xx * np.sin(th) + yy * np.cos(th)
    along = xx * np.cos(th) - yy * np.sin(th)
    half = rng.uniform(*scene.stripe_width_px) / 2
    v = rng.choice([-1, 1]) * rng.uniform(*scene.stripe_speed_px_s) * 1e-6  # px/µs
    t0 = rng.uniform(0, duration_us)
    life = rng.uniform(*scene.stripe_life_s) * 1e6
    r0 = rng.uniform(d.min(), d.max())
    keep = (rng.random(d.size) < rng.uniform(*scene.stripe_fill)) & (yy >= scene.stripe_min_row)
    keep &= np.abs(along - rng.uniform(along.min(), along.max())) < rng.uniform(
        *scene.stripe_length_px) / 2
    parts = []
    for edge, on in ((-half, v > 0), (half, v < 0)):  # a dark stripe: trailing edge ON
        tc = t0 + (d - (r0 + edge)) / v
        m = keep & (tc >= t0) & (tc <= t0 + life)
        parts.append((tc[m] + rng.exponential(jitter_us, m.sum()), xx[m], yy[m],
                      np.full(m.sum(), on)))
    return tuple(np.concatenate(pair) for pair in zip(*parts, strict=True))


def stripe_events(scene: SceneConfig, sweep: SweepConfig, rng):
    """Event columns of the scene's stripes: thin dark lines at random angles, each moving
    along its normal, whose two edges look like a width-2 pole.

    Parameters
    ----------
    scene : SceneConfig
    sweep : SweepConfig
        Its ``duration_s`` and ``jitter_us`` apply.
    rng : numpy.random.Generator

    Returns
    -------
    t, x, y, p : (N,) ndarray
        As :func:`pole_events`.
    """
    n = rng.poisson(scene.stripes_per_s * sweep.duration_s)
    parts = [_one_stripe(scene, sweep.duration_s * 1e6, sweep.jitter_us, rng) for _ in range(n)]
    if not parts:
        return tuple(np.empty(0) for _ in range(4))
    return tuple(np.concatenate(col) for col in zip(*parts, strict=True))


def synthetic_events(scene: SceneConfig, width_px: float, sweep: SweepConfig, rng):
    """One synthetic case: the pole, the stripes and uniform noise, as a sorted event array.

    Parameters
    ----------
    scene : SceneConfig
    width_px : float
        The pole's width, px.
    sweep : SweepConfig
    rng : numpy.random.Generator or int
        Randomness; the same seed gives the same events.

    Returns
    -------
    events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
    """
    rng = np.random.default_rng(rng)
    pole = pole_events(width_px, scene, sweep, rng)
    stripes = stripe_events(scene, sweep, rng)
    n = rng.poisson(scene.noise_hz * sweep.duration_s)
    noise = (rng.uniform(0, sweep.duration_s * 1e6, n), rng.integers(0, 128, n),
             rng.integers(0, 128, n), rng.integers(0, 2, n))
    t, x, y, p = (np.concatenate(c) for c in zip(pole, stripes, noise, strict=True))
    order = np.argsort(t, kind="stable")
    return make_events(np.rint(t[order]).astype(np.int64), x[order], y[order], p[order])
