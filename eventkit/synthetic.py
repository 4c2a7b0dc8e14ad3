"""Seeded synthetic event streams for tests and benchmarks.

Every generator takes ``rng`` (a :class:`numpy.random.Generator`, an integer seed or ``None``)
and returns an event array of :data:`eventkit.events.EVENT_DTYPE` sorted by time (equal
timestamps allowed). The same seed gives the same stream.

Notes
-----
Conventions are the project's: time in integer microseconds, pixels with the origin at the
top-left pixel, ``x`` to the right and ``y`` down, polarity 1 = ON (brighter), 0 = OFF.
Lines are given in the Hough network's parametrisation ``x sin(theta) + y cos(theta) = rho``
with ``theta`` in degrees, so ``theta = 90`` is the vertical line (column) ``x = rho`` and
``theta = 0`` the horizontal line (row) ``y = rho``.
"""

from __future__ import annotations

import numpy as np

from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE, make_events

__all__ = ["straight_edge", "pole_pair", "moving_edges_with_noise", "line_pixels"]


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
