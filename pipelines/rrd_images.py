"""Computing for :mod:`pipelines.rrd`: event images, Hough lines as segments, potential maps.

Pure functions of plain arrays (no rerun, no files).

Examples
--------
>>> clip_lines([90], [10], 128, 128).round(1).tolist()  # the vertical line x = 10
[[[10.5, 128.0], [10.5, 0.0]]]
"""

from __future__ import annotations

import numpy as np

ON_RGB = (0, 220, 0)
"""Colour of ON (brighter) events and positive potentials."""
OFF_RGB = (230, 40, 40)
"""Colour of OFF events."""


def event_image(events: np.ndarray, width: int, height: int) -> np.ndarray:
    """The events of a slot as an RGB image: ON green, OFF red, black where none.

    Parameters
    ----------
    events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
    width, height : int
        Sensor size, px.

    Returns
    -------
    (height, width, 3) uint8 ndarray
        A pixel with more ON than OFF events is ON-coloured, one with more OFF (or as many)
        OFF-coloured.

    Examples
    --------
    >>> from eventkit.events import make_events
    >>> img = event_image(make_events([0, 1], [3, 5], [2, 2], [1, 0]), 8, 4)
    >>> img[2, 3].tolist(), img[2, 5].tolist(), img[0, 0].tolist()
    ([0, 220, 0], [230, 40, 40], [0, 0, 0])
    """
    idx = events["y"].astype(np.int64) * width + events["x"].astype(np.int64)
    on = events["p"] != 0
    n_on = np.bincount(idx[on], minlength=width * height)
    n_off = np.bincount(idx[~on], minlength=width * height)
    img = np.zeros((width * height, 3), np.uint8)
    img[n_on > n_off] = ON_RGB
    img[(n_off >= n_on) & (n_off > 0)] = OFF_RGB
    return img.reshape(height, width, 3)


def clip_lines(theta_deg, rho, width: int, height: int) -> np.ndarray:
    """Segments of the Hough lines ``x sinθ + y cosθ = ρ`` inside the image, rerun coordinates.

    Parameters
    ----------
    theta_deg, rho : (K,) array_like
        Angles (deg) and distances (px) in the SNN's convention: ``x``, ``y`` pixel indices,
        origin at the top-left pixel's centre.
    width, height : int
        Image size, px.

    Returns
    -------
    (M, 2, 2) float64 ndarray
        The two end points ``(x, y)`` of each line that crosses the image, clipped to its
        border, in rerun's image coordinates (pixel ``i`` spans ``[i, i + 1]``, so 0.5 is
        added). Lines that miss the image are left out (``M <= K``).
    """
    return _clip(theta_deg, rho, width, height)[0]


def _clip(theta_deg, rho, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`clip_lines` and the mask of the lines kept."""
    th = np.deg2rad(np.asarray(theta_deg, np.float64))
    rho = np.asarray(rho, np.float64)
    s, c = np.sin(th), np.cos(th)
    p0 = np.stack([rho * s, rho * c], axis=-1)  # foot of the perpendicular from the origin
    d = np.stack([c, -s], axis=-1)  # direction along the line
    lo = np.full(th.shape, -np.inf)
    hi = np.full(th.shape, np.inf)
    ok = np.ones(th.shape, bool)
    for axis, size in ((0, width), (1, height)):
        a, b = -0.5, size - 0.5
        da, pa = d[:, axis], p0[:, axis]
        flat = np.abs(da) < 1e-12
        ok &= ~flat | ((pa >= a) & (pa <= b))
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = np.where(flat, -np.inf, (a - pa) / da)
            t2 = np.where(flat, np.inf, (b - pa) / da)
        lo = np.maximum(lo, np.minimum(t1, t2))
        hi = np.minimum(hi, np.maximum(t1, t2))
    ok &= hi > lo
    ends = np.stack([p0 + lo[:, None] * d, p0 + hi[:, None] * d], axis=1)[ok]
    return ends + 0.5, ok


def slot_lines(spikes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct lines of a slot's spikes.

    Returns
    -------
    lines : (K, 3) int64 ndarray
        ``(theta, rho, polarity)``, sorted.
    counts : (K,) int64 ndarray
        Spikes of each line in the slot.
    """
    if not len(spikes):
        return np.empty((0, 3), np.int64), np.empty(0, np.int64)
    keys = np.stack([spikes["theta"], spikes["rho"], spikes["polarity"]], axis=1)
    lines, counts = np.unique(keys.astype(np.int64), axis=0, return_counts=True)
    return lines, counts


def pole_lines(theta_deg: float, width_px: float, offset_px: float, row: float,
               width: int, height: int) -> np.ndarray:
    """The pole's two edges and centre line as image segments (see :func:`clip_lines`).

    The centre line passes through ``(offset_px, row)`` at angle ``theta_deg``
    (``ρ = l sinθ + row cosθ``); the edges lie ``width_px / 2`` either side of it.

    Returns
    -------
    (M, 2, 2) float64 ndarray
        Left edge, right edge, centre (those that cross the image; none when the
        detection's column is undefined).
    """
    if not (np.isfinite(theta_deg) and np.isfinite(width_px) and np.isfinite(offset_px)):
        return np.empty((0, 2, 2))
    th = np.deg2rad(theta_deg)
    rho_c = offset_px * np.sin(th) + row * np.cos(th)
    half = width_px / 2
    return clip_lines([theta_deg] * 3, [rho_c - half, rho_c + half, rho_c], width, height)


def potential_image(v: np.ndarray, threshold: float) -> np.ndarray:
    """The network's potentials as RGB: positive (ON) green, negative (OFF) red.

    Parameters
    ----------
    v : (180, 180) float ndarray
        :meth:`HoughSNN.potentials`: rows θ 0–179, columns ρ−1, paper units.
    threshold : float
        Firing threshold; ``|v| = threshold`` is full brightness (square-root scale, so
        that weak potentials show).

    Returns
    -------
    (180, 180, 3) uint8 ndarray

    Examples
    --------
    >>> v = np.zeros((180, 180)); v[0, 0], v[0, 1] = 40.0, -10.0
    >>> potential_image(v, 40.0)[0, :2].tolist()
    [[0, 255, 0], [127, 0, 0]]
    """
    a = np.sqrt(np.clip(np.abs(v) / threshold, 0.0, 1.0))
    level = (a * 255).astype(np.uint8)
    img = np.zeros((*v.shape, 3), np.uint8)
    img[..., 1] = np.where(v > 0, level, 0)
    img[..., 0] = np.where(v < 0, level, 0)
    return img
