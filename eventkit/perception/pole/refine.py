"""Sub-pixel pole edges from the events themselves, guided by the network's pair of lines.

The spiking network finds the pole; its spikes place each edge to about a pixel and trail a
fast edge (a neuron fires only after ~40 events have reached its bin, and its ±3 px
inhibition cuts a moving line's track into pieces). The events of the slot hold the edges far
more precisely: each edge leaves a sheet of events ``x = c + s·(y − row) + v·(t − t_mid)``
in (x, y, t). :func:`refine_pair` fits the two sheets of one pair jointly, one column per
edge with a common tilt ``s`` and velocity ``v`` (a rigid pole), by least squares over the
events of each edge's polarity within ``refine_window_px`` of the pair's own prediction,
twice, each time about the last fit. This is contrast maximisation's model with a squared
error in place of the contrast, started from the network's answer. The width comes from one
more fit whose windows reach only ``refine_inner_frac`` of the width inside the pole: the
pole's shaded face sends events of both polarities too, and within a symmetric window they
pull a narrow pole's edges inward (measured on the paper cases: −0.41 px at 4.6 px, 9 %).
The centre stays the symmetric fit's, which tolerates a larger prediction error.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from eventkit.perception.pole._refine_kernel import refine_kernel

if TYPE_CHECKING:
    from eventkit.perception.pole.config import PoleConfig

REFINE_ITERATIONS = 2
"""Selections and fits per pair: the second about the first fit's sheets."""


def _solve(x, dy, dt, sel_on, sel_off):
    """Least squares of ``x = c_on·[on] + c_off·[off] + s·dy + v·dt`` by its 4×4 normal
    equations (the design's columns are an indicator each, dy and dt); None if singular."""
    sel = sel_on | sel_off
    a = np.empty((int(sel.sum()), 4))
    on = sel_on[sel]
    a[:, 0] = on
    a[:, 1] = ~on
    a[:, 2] = dy[sel]
    a[:, 3] = dt[sel]
    try:
        sol = np.linalg.solve(a.T @ a, a.T @ x[sel])
    except np.linalg.LinAlgError:
        return None
    return sol if np.all(np.isfinite(sol)) else None


def _window(r, toward: float, half: float, inner: float) -> np.ndarray:
    """``|r| <= half``, but at most ``inner`` toward the other edge (``toward``: its side)."""
    if toward > 0:
        return (r >= -half) & (r <= min(half, inner))
    return (r <= half) & (r >= -min(half, inner))


def _selection(x, dy, dt, on, cols, slope, vel, half, inner, min_events):
    """Each edge's events within ``half`` of its sheet (at most ``inner`` toward the other
    edge), or None when an edge has fewer than ``min_events``."""
    shift = slope * dy + vel * dt
    sel_on = on & _window(x - cols[0] - shift, float(cols[1] - cols[0]), half, inner)
    sel_off = ~on & _window(x - cols[1] - shift, float(cols[0] - cols[1]), half, inner)
    if min(int(sel_on.sum()), int(sel_off.sum())) < min_events:
        return None
    return sel_on, sel_off


def refine_pair(x, y, t, on, c_on: float, c_off: float, theta_deg: float, t_mid: float,
                vel_px_per_us: float, cfg: PoleConfig):
    """Refit a pair's two edges to the slot's events (the numba kernel of
    :func:`refine_pair_reference`, which documents it; same arguments and result).

    Examples
    --------
    >>> from eventkit.perception.pole.config import PoleConfig
    >>> rng = np.random.default_rng(0)
    >>> t = rng.uniform(0, 50_000, 800)
    >>> y = rng.uniform(0, 128, 800)
    >>> on = np.arange(800) % 2 == 0          # ON edge at 40 + 2e-4·t, OFF 10 px right
    >>> x = 40 + 2e-4 * t + np.where(on, 0.0, 10.0) + rng.normal(0, 0.3, 800)
    >>> c_on, c_off, v = refine_pair(x, y, t, on, 44.0, 56.0, 90.0, 25_000, 0.0, PoleConfig())
    >>> round(c_on, 1), round(c_off, 1), round(v * 1e6)     # truth: 45, 55 at 25 ms, 200 px/s
    (45.0, 55.0, 200)
    """
    slope = -1.0 / math.tan(math.radians(theta_deg)) if theta_deg % 180 else 0.0
    c_on, c_off, vel, ok = refine_kernel(
        np.asarray(x, np.float64), np.asarray(y, np.float64), np.asarray(t, np.float64),
        np.asarray(on, np.bool_), float(c_on), float(c_off), slope, float(t_mid),
        float(vel_px_per_us), float(cfg.row_px), float(cfg.refine_window_px),
        float(cfg.refine_inner_frac), int(cfg.refine_min_events), REFINE_ITERATIONS,
        math.tan(math.radians(cfg.max_tilt_deg)))
    return (float(c_on), float(c_off), float(vel)) if ok else None


def refine_pair_reference(x, y, t, on, c_on: float, c_off: float, theta_deg: float,
                          t_mid: float, vel_px_per_us: float, cfg: PoleConfig):
    """Refit a pair's two edges to the slot's events (plain NumPy).

    Parameters
    ----------
    x, y, t : (N,) float ndarray
        The slot's events: column, row (px), time (µs from the slot's start).
    on : (N,) bool ndarray
        Their polarity (True: ON).
    c_on, c_off : float
        Columns of the ON and OFF edge at ``cfg.row_px`` and time ``t_mid``, px.
    theta_deg : float
        The pair's Hough angle (90: vertical).
    t_mid : float
        µs from the slot's start.
    vel_px_per_us : float
        The pair's column velocity.

    Returns
    -------
    tuple (c_on, c_off, velocity) or None
        Refitted columns at ``t_mid`` (px) and velocity (px/µs); None when an edge has fewer
        than ``cfg.refine_min_events`` events in its window or the fit is degenerate.

    Examples
    --------
    >>> from eventkit.perception.pole.config import PoleConfig
    >>> rng = np.random.default_rng(0)
    >>> t = rng.uniform(0, 50_000, 800)
    >>> y = rng.uniform(0, 128, 800)
    >>> on = np.arange(800) % 2 == 0          # ON edge at 40 + 2e-4·t, OFF 10 px right
    >>> x = 40 + 2e-4 * t + np.where(on, 0.0, 10.0) + rng.normal(0, 0.3, 800)
    >>> fit = refine_pair_reference(x, y, t, on, 44.0, 56.0, 90.0, 25_000, 0.0, PoleConfig())
    >>> [round(v, 1) for v in fit[:2]], round(fit[2] * 1e6)
    ([45.0, 55.0], 200)
    """
    slope = -1.0 / math.tan(math.radians(theta_deg)) if theta_deg % 180 else 0.0
    dy = y - cfg.row_px
    dt = t - t_mid
    cols = np.array([c_on, c_off], np.float64)
    vel = float(vel_px_per_us)
    for _ in range(REFINE_ITERATIONS):
        sel = _selection(x, dy, dt, on, cols, slope, vel, cfg.refine_window_px, math.inf,
                         cfg.refine_min_events)
        if sel is None:
            return None
        sol = _solve(x, dy, dt, *sel)
        if sol is None:
            return None
        cols, slope, vel = sol[:2], float(sol[2]), float(sol[3])
    # the width: the edges refitted once more with their inner windows cut to a share of
    # the width, so that events from the pole's face do not pull a narrow pole's edges in
    inner = cfg.refine_inner_frac * abs(float(cols[1] - cols[0]))
    sel = _selection(x, dy, dt, on, cols, slope, vel, cfg.refine_window_px, inner,
                     cfg.refine_min_events)
    sol = None if sel is None else _solve(x, dy, dt, *sel)
    if sol is not None:
        mid, half_width = (cols[0] + cols[1]) / 2, (sol[1] - sol[0]) / 2
        cols = np.array([mid - half_width, mid + half_width])
    if abs(slope) > math.tan(math.radians(cfg.max_tilt_deg)):
        return None
    return float(cols[0]), float(cols[1]), vel
