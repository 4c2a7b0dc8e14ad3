"""Pole detection from Hough line spikes (Algorithm 2 of the paper, and a robust variant).

A pole is two nearly parallel lines of opposite polarity: when the camera moves sideways, one
edge of a dark pole turns pixels darker (OFF), the other brighter (ON). Per time slot
(default 50 ms) the :class:`PoleDetector` looks at the Hough network's output spikes
(:data:`eventkit.events.SPIKE_DTYPE`) and emits at most one pole ``P(t, θ, w, l)``
(:data:`POLE_DTYPE`).

Notes
-----
Hough convention (paper, Eq. 1): a line is ``x·sinθ + y·cosθ = ρ`` with ``θ`` in degrees,
0…179, and ``ρ`` in px; ``θ = 90`` is the vertical line ``x = ρ``, ``θ = 0`` the horizontal
line ``y = ρ``. Pixel origin at the top-left, ``x`` to the right, ``y`` down; columns are pixel
indices as the events carry them. The column of a line at row ``y`` is
``(ρ − y·cosθ) / sinθ``.

Angle wrap: ``θ = 1°`` and ``θ = 179°`` describe lines 2° apart, but their normals
``(sinθ, cosθ)`` point nearly opposite ways, so the same ``ρ`` means opposite sides of the
origin. The paper method therefore compares such a pair after re-expressing the second line
as ``(θ − 180°, −ρ)``: the angle difference is taken modulo 180° and the width is then
``|ρ₁ + ρ₂|``. The robust method only considers poles within ``max_tilt_deg`` of vertical,
where no wrap occurs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from eventkit.camera import Camera
from eventkit.errors import ConfigError, EventkitError
from eventkit.events import check_monotonic
from eventkit.slots import advance, check_not_before, slot_runs

POLE_DTYPE = np.dtype([("t", "<i8"), ("theta", "<f4"), ("width", "<f4"), ("offset", "<f4")])
"""dtype of a pole detection: ``t`` µs (int64, end of the time slot, exclusive), ``theta``
deg (float32, Hough angle of the centre line, 90 = vertical), ``width`` px (float32, distance
between the two edges, perpendicular to them), ``offset`` px (float32, ``l``: the centre
line's column at the reference row, from the left edge)."""

METHODS = ("paper", "robust")

_SPIKE_FIELDS = ("t", "theta", "rho", "polarity")


@dataclass(frozen=True, kw_only=True)
class PoleConfig:
    """Parameters of :class:`PoleDetector`.

    Examples
    --------
    >>> PoleConfig().slot_ms, PoleConfig(method="paper").method
    (50.0, 'paper')
    """

    slot_ms: float = 50.0
    """Time slot, ms (paper, Sect. 6: one V-REP simulation step of 50 ms)."""
    max_dtheta_deg: float = 5.0
    """Largest angle difference of the two edges, deg (paper, Sect. 4.2: "parallel or the
    difference of the angle is tiny"; DESIGN.md fixes 5°)."""
    min_width_px: float = 2.0
    """Smallest accepted width, px (DESIGN.md: default 2 px; the paper says only "minimum")."""
    method: str = "robust"
    """``"paper"`` (Algorithm 2 as worded) or ``"robust"`` (ours); robust is the default
    because it measured better on synthetic and real data (docs/algorithms.md)."""
    row: float = 64.0
    """Image row at which the column ``l`` is measured, px (paper, Algorithm 3: ``l − 64``)."""
    sensor_width: int = 128
    """Sensor width, px (DVS128); robust method: the pole's centre must lie inside."""
    sensor_height: int = 128
    """Sensor height, px (DVS128)."""
    # --- robust method -------------------------------------------------------------------
    cluster_dtheta_deg: int = 3
    """Robust: half-width in θ of a line cluster, deg (ours; the SNN's ±3° inhibition)."""
    cluster_drho_px: int = 3
    """Robust: half-width in ρ of a line cluster, px (ours; the SNN's ±3 px inhibition)."""
    min_support: int = 2
    """Robust: fewest spikes for a line cluster (ours; one spike is often noise)."""
    max_lines: int = 8
    """Robust: most line clusters extracted per polarity and slot (ours)."""
    max_width_px: float = 60.0
    """Robust: largest plausible width, px (ours; a 0.1 m pole is 20 px at 0.5 m, 60 px at
    0.17 m, closer than the robot's head can approach)."""
    max_tilt_deg: float = 45.0
    """Robust: largest tilt of the pole from vertical, deg (ours; a pole stands upright and
    the head's roll stays well below this)."""
    gate_column_px: float = 10.0
    """Robust: largest distance of the centre column from the track's velocity-compensated
    prediction, px, times √(slots since the last detection) (ours; a steady sweep is
    predicted within a few px, the margin covers its reversals)."""
    gate_width_frac: float = 0.5
    """Robust: largest relative change of the width from the track's, plus 1 px (ours)."""
    max_speed_px_s: float = 300.0
    """Robust: fastest image motion of the pole a new track allows, px/s (ours; the real pen
    sweeps reached ≈ 260 px/s, the simulated head yaw ≈ 70 px/s)."""
    track_timeout_slots: int = 10
    """Robust: slots without a detection after which the track is dropped (ours; 0.5 s)."""
    drift_correction: bool = True
    """Robust: measure the width at one instant, using the edges' common drift over the slot
    (ours; the pole moves several px per slot)."""
    column_at_slot_end: bool = True
    """Robust: report the column at the slot's end (its ``t``) rather than its mid (ours)."""

    def __post_init__(self) -> None:
        for name in ("slot_ms", "max_dtheta_deg", "min_width_px", "row", "max_width_px",
                     "max_tilt_deg", "gate_column_px", "gate_width_frac", "max_speed_px_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise ConfigError(f"pole.{name}={value!r}: must be a number")
        for name in ("drift_correction", "column_at_slot_end"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"pole.{name}={getattr(self, name)!r}: must be true or false")
        _positive(self, "slot_ms")
        if round(self.slot_ms * 1000) < 1:
            raise ConfigError(f"pole.slot_ms={self.slot_ms!r}: must be at least 0.001 ms")
        if not (0 <= self.max_dtheta_deg < 90):
            raise ConfigError(
                f"pole.max_dtheta_deg={self.max_dtheta_deg!r}: must lie in [0, 90) degrees"
            )
        if not (self.min_width_px >= 0 and math.isfinite(self.min_width_px)):
            raise ConfigError(f"pole.min_width_px={self.min_width_px!r}: must be >= 0")
        if self.method not in METHODS:
            raise ConfigError(f"pole.method={self.method!r}: expected one of {METHODS}")
        if not math.isfinite(self.row):
            raise ConfigError(f"pole.row={self.row!r}: must be a finite row, px")
        for name in ("sensor_width", "sensor_height", "min_support", "max_lines",
                     "track_timeout_slots"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ConfigError(f"pole.{name}={value!r}: must be an integer >= 1")
        for name in ("cluster_dtheta_deg", "cluster_drho_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ConfigError(f"pole.{name}={value!r}: must be an integer >= 0")
        if not self.max_width_px > self.min_width_px:
            raise ConfigError(
                f"pole.max_width_px={self.max_width_px!r}: must exceed min_width_px="
                f"{self.min_width_px!r}"
            )
        if not (0 < self.max_tilt_deg <= 80):
            raise ConfigError(f"pole.max_tilt_deg={self.max_tilt_deg!r}: must lie in (0, 80]")
        _positive(self, "gate_column_px")
        _positive(self, "gate_width_frac")
        _positive(self, "max_speed_px_s")

    @property
    def slot_us(self) -> int:
        """The time slot in integer µs."""
        return int(round(self.slot_ms * 1000))

    @classmethod
    def for_camera(cls, camera: Camera, **kwargs) -> PoleConfig:
        """A config for ``camera``'s sensor size, the reference row at its centre row."""
        kwargs.setdefault("row", camera.height / 2)
        return cls(sensor_width=camera.width, sensor_height=camera.height, **kwargs)


def _positive(cfg, name: str) -> None:
    value = getattr(cfg, name)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"pole.{name}={value!r}: must be a positive number")


def line_column(theta_deg, rho, row):
    """Column where the line ``x·sinθ + y·cosθ = ρ`` crosses ``row``.

    Parameters
    ----------
    theta_deg, rho : float or ndarray
        Hough angle (deg) and distance (px).
    row : float
        Image row, px.

    Returns
    -------
    column : float or ndarray
        ``(ρ − row·cosθ) / sinθ`` px; NaN where ``sinθ == 0`` (a horizontal line).

    Examples
    --------
    >>> round(float(line_column(90.0, 40.0, 64.0)), 9)
    40.0
    >>> round(float(line_column(45.0, 64.0 * 2 ** 0.5, 64.0)), 6)   # x + y = 128 at y = 64
    64.0
    """
    th = np.deg2rad(np.asarray(theta_deg, dtype=np.float64))
    s = np.sin(th)
    with np.errstate(divide="ignore", invalid="ignore"):
        col = np.where(s == 0.0, np.nan, (np.asarray(rho, np.float64) - row * np.cos(th)) / s)
    return col[()] if np.ndim(col) == 0 else col


def check_spikes(spikes: np.ndarray, where: str) -> None:
    """Raise :class:`EventkitError` unless ``spikes`` is a 1-D array with the spike fields."""
    names = getattr(getattr(spikes, "dtype", None), "names", None) or ()
    missing = [f for f in _SPIKE_FIELDS if f not in names]
    if missing or spikes.ndim != 1:
        raise EventkitError(
            f"{where}: expected a 1-D structured array with fields {_SPIKE_FIELDS} "
            f"(eventkit.events.SPIKE_DTYPE), got dtype {getattr(spikes, 'dtype', None)}"
        )
    th = spikes["theta"]
    if th.size and (th.min() < 0 or th.max() > 179):
        raise EventkitError(f"{where}: theta must lie in 0..179 deg, got {th.min()}..{th.max()}")


# --------------------------------------------------------------------------------------
# The paper's rule
# --------------------------------------------------------------------------------------


def paper_pole(theta, rho, polarity, *, max_dtheta_deg=5.0, min_width_px=2.0, row=64.0):
    """Algorithm 2's pole among one slot's spikes, exactly as the paper words it.

    Among all pairs of spikes of opposite polarity whose angles differ by at most
    ``max_dtheta_deg`` (modulo 180°), take the pair with the smallest ``|Δρ|`` that is at
    least ``min_width_px``.

    Parameters
    ----------
    theta : (N,) int ndarray
        Spike angles, deg, 0…179.
    rho : (N,) int ndarray
        Spike distances, px.
    polarity : (N,) int ndarray
        ±1.
    max_dtheta_deg, min_width_px, row : float
        See :class:`PoleConfig`.

    Returns
    -------
    pole : tuple (theta, width, offset) of floats, or None
        ``theta`` the mean angle (deg, in [0, 180)), ``width = |Δρ|`` (px), ``offset`` the
        centre line's column at ``row`` (px; NaN for a horizontal centre line).

    Notes
    -----
    Ties (integer ``ρ`` makes them common) go to the smaller ``|Δθ|``, then to the most recent
    pair: the larger index of its later spike, then of its earlier one. For a pair across the
    wrap (``|θ₁ − θ₂| > 90``) the second line is taken as ``(θ₂ ∓ 180, −ρ₂)``.

    Examples
    --------
    >>> th, w, l = paper_pole(np.array([90, 90, 90]), np.array([40, 41, 50]),
    ...                       np.array([1, -1, -1]))     # pairs 40 (ON) with 50 (OFF)
    >>> th, w, round(l, 9)
    (90.0, 10.0, 45.0)
    """
    theta = np.asarray(theta, np.int64)
    rho = np.asarray(rho, np.int64)
    polarity = np.asarray(polarity)
    ip = np.flatnonzero(polarity > 0)
    im = np.flatnonzero(polarity < 0)
    if ip.size == 0 or im.size == 0:
        return None
    best = None  # (drho, |dtheta|, -later, -earlier, i, j, theta_j', rho_j')
    # Pairs are examined in blocks of positive spikes to bound memory.
    block = max(1, 200_000 // im.size)
    tm, rm = theta[im], rho[im]
    for start in range(0, ip.size, block):
        i = ip[start:start + block, None]
        ti, ri = theta[i], rho[i]
        dth = ti - tm[None, :]
        wrap = np.abs(dth) > 90
        sign = np.sign(dth)
        tj = np.where(wrap, tm[None, :] + 180 * sign, tm[None, :])
        rj = np.where(wrap, -rm[None, :], rm[None, :])
        adth = np.abs(ti - tj)
        drho = np.abs(ri - rj)
        ok = (adth <= max_dtheta_deg) & (drho >= min_width_px)
        if not ok.any():
            continue
        a, b = np.nonzero(ok)
        ii = ip[start + a]
        jj = im[b]
        later = np.maximum(ii, jj)
        earlier = np.minimum(ii, jj)
        keys = (-earlier, -later, adth[a, b], drho[a, b])
        k = np.lexsort(keys)[0]
        cand = (int(drho[a[k], b[k]]), int(adth[a[k], b[k]]), -int(later[k]),
                -int(earlier[k]), int(ii[k]), int(tj[a[k], b[k]]), int(rj[a[k], b[k]]))
        if best is None or cand[:4] < best[:4]:
            best = cand
    if best is None:
        return None
    drho, _, _, _, i, tj, rj = best
    tc = (theta[i] + tj) / 2.0
    rc = (rho[i] + rj) / 2.0
    if tc < 0:
        tc, rc = tc + 180.0, -rc
    elif tc >= 180:
        tc, rc = tc - 180.0, -rc
    return float(tc), float(drho), float(line_column(tc, rc, row))


# --------------------------------------------------------------------------------------
# The robust method
# --------------------------------------------------------------------------------------


def _box_sum(h: np.ndarray, rt: int, rr: int) -> np.ndarray:
    """Sum of ``h`` over the (2rt+1) x (2rr+1) window centred on each cell (zero padding)."""
    n0, n1 = h.shape
    p = np.zeros((n0 + 2 * rt + 1, n1 + 2 * rr + 1))  # np.pad costs more than the sums here
    p[rt + 1:rt + 1 + n0, rr + 1:rr + 1 + n1] = h
    c = p.cumsum(0).cumsum(1)
    w0, w1 = 2 * rt + 1, 2 * rr + 1
    return (c[w0:w0 + n0, w1:w1 + n1] - c[:n0, w1:w1 + n1]
            - c[w0:w0 + n0, :n1] + c[:n0, :n1])


def _box_region(h: np.ndarray, rt: int, rr: int, rows: slice, cols: slice) -> np.ndarray:
    """:func:`_box_sum` of ``h``, but only for the cells ``[rows, cols]``.

    Every cell a window there can reach lies in ``h`` widened by the radii, so the box sum of
    that sub-array equals the full one on ``[rows, cols]``.
    """
    n0, n1 = h.shape
    a, c = max(rows.start - rt, 0), max(cols.start - rr, 0)
    sub = _box_sum(h[a:min(rows.stop + rt, n0), c:min(cols.stop + rr, n1)], rt, rr)
    return sub[rows.start - a:rows.stop - a, cols.start - c:cols.stop - c]


LINE_DTYPE = np.dtype([("theta", "<f8"), ("rho", "<f8"), ("support", "<f8"),
                       ("t_mean", "<f8"), ("s_tt", "<f8"), ("s_tr", "<f8")])
"""dtype of a line cluster (robust method): mean ``theta`` (deg) and ``rho`` (px) of its
spikes, ``support`` (spike count, or summed weights), ``t_mean`` (µs, relative to the slot's
start), and the
centred sums ``s_tt = Σ(t − t̄)²`` (µs²) and ``s_tr = Σ(t − t̄)(ρ − ρ̄)`` (µs·px) from which
the drift of ``ρ`` over the slot is estimated."""


def cluster_lines(theta, rho, wt, rt, rr, min_support, max_lines) -> np.ndarray:
    """Greedy non-maximum suppression in (θ, ρ): each spike's line number, or −1.

    The plain NumPy reference of :func:`_cluster_kernel` (same arguments, same result).
    """
    labels = np.full(theta.size, -1, np.int64)
    if not theta.size:
        return labels
    r0 = int(rho.min())
    h = np.zeros((180, int(rho.max()) - r0 + 1), np.float64)
    np.add.at(h, (theta, rho - r0), wt)
    box = _box_sum(h, rt, rr)
    for line in range(max_lines):
        k = int(np.argmax(box))
        if box.flat[k] < min_support:
            break
        tk, rk = divmod(k, h.shape[1])
        member = ((labels < 0) & (np.abs(theta - tk) <= rt) & (np.abs(rho - r0 - rk) <= rr))
        if not member.any():  # only round-off left in the histogram
            break
        labels[member] = line
        np.add.at(h, (theta[member], rho[member] - r0), -wt[member])
        # the removed spikes lie within the window around (tk, rk): only box cells within
        # twice the radii of it change
        rows = slice(max(tk - 2 * rt, 0), min(tk + 2 * rt + 1, h.shape[0]))
        cols = slice(max(rk - 2 * rr, 0), min(rk + 2 * rr + 1, h.shape[1]))
        box[rows, cols] = _box_region(h, rt, rr, rows, cols)
    return labels


@numba.njit(cache=True)
def _cluster_kernel(theta, rho, wt, rt, rr, min_support, max_lines):
    n = theta.size
    labels = np.full(n, -1, np.int64)
    r0 = rho.min()
    n0, n1 = 180, rho.max() - r0 + 1
    h = np.zeros((n0, n1))
    for i in range(n):
        h[theta[i], rho[i] - r0] += wt[i]
    # integral image, then window sums: exact for integer weights, like the reference's
    c = np.zeros((n0 + 1, n1 + 1))
    for a in range(n0):
        for b in range(n1):
            c[a + 1, b + 1] = h[a, b] + c[a, b + 1] + c[a + 1, b] - c[a, b]
    box = np.empty((n0, n1))
    for a in range(n0):
        a0, a1 = max(a - rt, 0), min(a + rt + 1, n0)
        for b in range(n1):
            b0, b1 = max(b - rr, 0), min(b + rr + 1, n1)
            box[a, b] = c[a1, b1] - c[a0, b1] - c[a1, b0] + c[a0, b0]
    for line in range(max_lines):
        best, tk, rk = -np.inf, 0, 0
        for a in range(n0):  # first maximum in row-major order, as np.argmax
            for b in range(n1):
                if box[a, b] > best:
                    best, tk, rk = box[a, b], a, b
        if best < min_support:
            break
        found = False
        for i in range(n):
            if (labels[i] < 0 and abs(theta[i] - tk) <= rt
                    and abs(rho[i] - r0 - rk) <= rr):
                labels[i] = line
                h[theta[i], rho[i] - r0] -= wt[i]
                found = True
        if not found:
            break
        for a in range(max(tk - 2 * rt, 0), min(tk + 2 * rt + 1, n0)):
            for b in range(max(rk - 2 * rr, 0), min(rk + 2 * rr + 1, n1)):
                _box_cell(h, box, a, b, rt, rr)
    return labels


@numba.njit(cache=True)
def _box_cell(h, box, a, b, rt, rr):
    total = 0.0
    for i in range(max(a - rt, 0), min(a + rt + 1, h.shape[0])):
        for j in range(max(b - rr, 0), min(b + rr + 1, h.shape[1])):
            total += h[i, j]
    box[a, b] = total


def extract_lines(theta, rho, t=None, weight=None, *, cluster_dtheta_deg=3,
                  cluster_drho_px=3, min_support=2, max_lines=8):
    """Group one polarity's spikes into lines by greedy non-maximum suppression.

    Repeatedly take the (θ, ρ) window of ``(2·cluster_dtheta_deg+1) × (2·cluster_drho_px+1)``
    cells holding the most unassigned spikes; its spikes form one line, with sub-pixel
    ``θ`` and ``ρ`` the means of its spikes.

    Parameters
    ----------
    theta, rho : (N,) int ndarray
        Spike angles (deg, 0…179) and distances (px).
    t : (N,) int ndarray, optional
        Spike times, µs (for the drift statistics; zeros if omitted).
    weight : (N,) ndarray, optional
        Weight of each spike (default 1); e.g. the accumulator votes of frame-Hough lines
        (:mod:`eventkit.framehough`). Supports and means are weighted.
    cluster_dtheta_deg, cluster_drho_px, min_support, max_lines : int
        See :class:`PoleConfig`.

    Returns
    -------
    lines : (K,) structured ndarray of :data:`LINE_DTYPE`
        Strongest first (ties: lowest θ, then lowest ρ of the window's centre).

    Examples
    --------
    >>> lines = extract_lines(np.array([90, 90, 91, 30]), np.array([40, 41, 40, 5]))
    >>> lines[["theta", "rho", "support"]].tolist()   # the lone spike at 30 deg is no line
    [(90.33333333333333, 40.333333333333336, 3.0)]
    """
    theta = np.asarray(theta, np.int64)
    rho = np.asarray(rho, np.int64)
    tt = np.zeros(theta.size) if t is None else np.asarray(t, np.float64)
    wt = np.ones(theta.size) if weight is None else np.asarray(weight, np.float64)
    args = (theta, rho, wt, cluster_dtheta_deg, cluster_drho_px, float(min_support),
            max_lines)
    # the kernel's box sums are exact, hence equal to the reference's, for integer weights
    exact = bool(np.all(wt == np.round(wt)) and np.all(np.abs(wt) < 2**40))
    labels = _cluster_kernel(*args) if (exact and theta.size) else cluster_lines(*args)
    out = []
    for k in range(int(labels.max()) + 1 if labels.size else 0):
        member = labels == k
        r, tm, w = rho[member].astype(np.float64), tt[member], wt[member]
        sw = w.sum()
        rm, tmm = (w @ r) / sw, (w @ tm) / sw
        dt = tm - tmm
        out.append(((w @ theta[member]) / sw, rm, sw, tmm, float(w @ (dt * dt)),
                    float(w @ (dt * (r - rm)))))
    return np.array(out, dtype=LINE_DTYPE)


@dataclass
class _Track:
    """The robust method's track of the pole across slots."""

    slot: int
    """Slot of the last detection."""
    column: float
    """Filtered centre column at the middle of that slot, px."""
    velocity: float
    """Column velocity, px per slot (0 until the second detection)."""
    width: float
    """Filtered width, px."""
    hits: int = 1
    """Detections so far; a track of one detection is tentative."""


def _robust_candidates(lp: np.ndarray, lm: np.ndarray, cfg: PoleConfig) -> np.ndarray:
    """Every admissible pairing of an ON line with an OFF line.

    Returns
    -------
    (M, 6) float64 ndarray
        theta (deg), width (px), column (px, at time ``t_mid``), support (the weaker line's),
        total support, ``t_mid`` (µs from the slot's start: the mean of the two lines' mean
        spike times).
    """
    if lp.size == 0 or lm.size == 0:
        return np.empty((0, 6))
    a, b = lp[:, None], lm[None, :]
    shape = (lp.size, lm.size)
    tc = (a["theta"] + b["theta"]) / 2
    tmid = np.broadcast_to((a["t_mean"] + b["t_mean"]) / 2, shape)
    ra = np.broadcast_to(a["rho"], shape)
    rb = np.broadcast_to(b["rho"], shape)
    if cfg.drift_correction:
        # One drift of rho for both edges (a rigid pole), pooled from their spikes; each
        # line's rho is moved from its own mean time to the pair's t_mid.
        stt = a["s_tt"] + b["s_tt"]
        with np.errstate(divide="ignore", invalid="ignore"):
            beta = np.where(stt > 0, (a["s_tr"] + b["s_tr"]) / stt, 0.0)
        ra = ra + beta * (tmid - a["t_mean"])
        rb = rb + beta * (tmid - b["t_mean"])
    ca = line_column(np.broadcast_to(a["theta"], shape), ra, cfg.row)
    cb = line_column(np.broadcast_to(b["theta"], shape), rb, cfg.row)
    width = np.abs(ca - cb) * np.sin(np.deg2rad(tc))
    col = (ca + cb) / 2
    ok = ((np.abs(a["theta"] - b["theta"]) <= cfg.max_dtheta_deg)
          & (np.abs(tc - 90) <= cfg.max_tilt_deg)
          & (width >= cfg.min_width_px) & (width <= cfg.max_width_px)
          & (col >= 0) & (col <= cfg.sensor_width - 1))
    sup = np.broadcast_to(np.minimum(a["support"], b["support"]), shape)
    tot = np.broadcast_to(a["support"] + b["support"], shape)
    return np.stack([tc[ok], width[ok], col[ok], sup[ok], tot[ok], tmid[ok]], axis=1)


def robust_pole(theta, rho, t, polarity, cfg: PoleConfig, track: _Track | None, slot: int,
                weight=None):
    """The robust method's pole for one slot, and the updated track.

    1. Lines are extracted per polarity (:func:`extract_lines`).
    2. Every ON line is paired with every OFF line; a pair counts if the lines are within
       ``max_dtheta_deg``, their mean angle within ``max_tilt_deg`` of vertical, and the
       width (at ``cfg.row``, perpendicular to the lines, both edges taken at the same
       instant when ``drift_correction``) between ``min_width_px`` and ``max_width_px``.
    3. With a live track (a detection within ``track_timeout_slots``), only pairs whose
       column lies within ``gate_column_px·√gap`` of the track's prediction (plus
       ``max_speed_px_s`` of motion while the track has a single detection and no velocity
       yet) and whose width is within ``gate_width_frac`` (+1 px) of the track's count. A
       confirmed track with no such pair gives no pole; a tentative one is dropped.
    4. The pair with the most support (the weaker line's spike count) wins; ties go to the
       larger total support, then the nearer to the prediction, then the narrower.
    5. The track is updated (alpha-beta filter on the column, α = 0.7, β = 0.3; the width
       smoothed by halves). With ``column_at_slot_end`` the reported column is moved from
       the pair's mean spike time to the slot's end with the track's velocity.

    Parameters
    ----------
    theta, rho, t, polarity : (N,) ndarray
        The slot's spikes; ``t`` in µs relative to the slot's start.
    weight : (N,) ndarray, optional
        Per-spike weights (see :func:`extract_lines`).

    Returns
    -------
    pole : tuple (theta, width, offset) or None
    track : _Track or None
    """
    if track is not None and slot - track.slot > cfg.track_timeout_slots:
        track = None
    kw = dict(cluster_dtheta_deg=cfg.cluster_dtheta_deg, cluster_drho_px=cfg.cluster_drho_px,
              min_support=cfg.min_support, max_lines=cfg.max_lines)
    pos = polarity > 0
    wt = np.ones(theta.size) if weight is None else weight
    lines_p = extract_lines(theta[pos], rho[pos], t[pos], wt[pos], **kw)
    lines_m = extract_lines(theta[~pos], rho[~pos], t[~pos], wt[~pos], **kw)
    cand = _robust_candidates(lines_p, lines_m, cfg)
    if cand.shape[0] == 0:
        return None, track
    k = None
    if track is not None:
        gap = slot - track.slot
        pred = track.column + track.velocity * gap
        dist = np.abs(cand[:, 2] - pred)
        gate = cfg.gate_column_px * math.sqrt(gap)
        if track.hits == 1:  # velocity unknown yet: allow the fastest plausible motion
            gate += cfg.max_speed_px_s * cfg.slot_ms / 1000 * gap
        gated = ((dist <= gate)
                 & (np.abs(cand[:, 1] - track.width) <= cfg.gate_width_frac * track.width + 1))
        if gated.any():
            idx = np.flatnonzero(gated)
            k = idx[np.lexsort((cand[idx, 1], dist[idx], -cand[idx, 4], -cand[idx, 3]))[0]]
        elif track.hits > 1:
            return None, track
        else:
            track = None  # a tentative track that found no follower is replaced
    if k is None:
        k = np.lexsort((cand[:, 1], -cand[:, 4], -cand[:, 3]))[0]
    tc, width, col, t_mid = (float(cand[k, i]) for i in (0, 1, 2, 5))
    if track is None:
        track = _Track(slot=slot, column=col, velocity=0.0, width=width)
    elif track.hits == 1:
        gap = slot - track.slot
        track = _Track(slot=slot, column=col, velocity=(col - track.column) / gap,
                       width=(width + track.width) / 2, hits=2)
    else:
        gap = slot - track.slot
        pred = track.column + track.velocity * gap
        resid = col - pred
        # alpha-beta filter on the column (alpha 0.7, beta 0.3), exponential on the width
        track = _Track(slot=slot, column=pred + 0.7 * resid,
                       velocity=track.velocity + 0.3 * resid / gap,
                       width=track.width + 0.5 * (width - track.width), hits=track.hits + 1)
    if cfg.column_at_slot_end:
        # the measurement refers to t_mid; move it to the slot's end (velocity per slot)
        col = col + track.velocity * (cfg.slot_us - t_mid) / cfg.slot_us
    return (tc, width, col), track


# --------------------------------------------------------------------------------------
# The streaming stage
# --------------------------------------------------------------------------------------


@dataclass
class PoleState:
    """Explicit state of :class:`PoleDetector` (made by :meth:`PoleDetector.reset`)."""

    slot: int | None = None
    """Index of the open slot (``t // slot_us``), or None before the first spike."""
    pending: list = field(default_factory=list)
    """Copies of the open slot's spikes, in arrival order."""
    last_t: int | None = None
    """Timestamp of the last spike received, µs."""
    complete_until: int | None = None
    """The stream is complete before this time, µs (from ``process(..., until=...)``)."""
    track: _Track | None = None
    """Robust method: the pole's track across slots."""


class PoleDetector:
    """Streaming pole detector: one pole per time slot at most (Algorithm 2).

    Parameters
    ----------
    config : PoleConfig, optional

    Notes
    -----
    Slot ``k`` holds the spikes with ``k·slot ≤ t < (k+1)·slot`` (µs); its pole carries
    ``t = (k+1)·slot``. A slot is closed when a spike of a later slot arrives, when
    ``process(spikes, until=u)`` says that no spike earlier than ``u`` is still to come
    (slots ending at or before ``u``), or at :meth:`finish`. Slots without a pole emit
    nothing. Spikes must come in time order.

    Examples
    --------
    >>> from eventkit.events import SPIKE_DTYPE
    >>> sp = np.array([(1000, 90, 40, 1), (2000, 90, 50, -1)], dtype=SPIKE_DTYPE)
    >>> det = PoleDetector(PoleConfig(method="paper"))
    >>> det.process(sp).size, det.finish().tolist()
    (0, [(50000, 90.0, 10.0, 45.0)])
    """

    def __init__(self, config: PoleConfig | None = None):
        self.config = config if config is not None else PoleConfig()
        self.reset()

    def reset(self) -> None:
        """Return to the state of a freshly built detector."""
        self.state = PoleState()

    def process(self, spikes: np.ndarray, until: int | None = None) -> np.ndarray:
        """Consume spikes; return the poles of the slots this closes.

        Parameters
        ----------
        spikes : (N,) structured ndarray of :data:`~eventkit.events.SPIKE_DTYPE`
            Time-ordered spikes (``t`` µs, ``theta`` deg, ``rho`` px, ``polarity`` ±1).
        until : int, optional
            The stream is complete before this time (µs): slots ending at or before it are
            closed now.

        Returns
        -------
        poles : (M,) structured ndarray of :data:`POLE_DTYPE`
        """
        check_spikes(spikes, "pole")
        st = self.state
        t = spikes["t"]
        check_monotonic(t, previous=st.last_t, where="pole: spikes")
        check_not_before(t, st.complete_until, "pole: spike")
        out = []
        for kk, a, b in slot_runs(t, self.config.slot_us):
            if st.pending and kk != st.slot:
                out.append(self._close())
            st.slot = kk
            st.pending.append(spikes[a:b].copy())
        if t.size:
            st.last_t = int(t[-1])
        if until is not None:
            st.complete_until = advance(st.complete_until, until)
            if st.slot is not None and st.pending and (
                    (st.slot + 1) * self.config.slot_us <= int(until)):
                out.append(self._close())
        return _stack(out)

    def finish(self) -> np.ndarray:
        """Close the open slot; return its pole (if any) as a (0,) or (1,) POLE_DTYPE array."""
        out = [self._close()] if self.state.pending else []
        return _stack(out)

    def _close(self) -> np.ndarray:
        st = self.state
        cfg = self.config
        sp = np.concatenate(st.pending)
        st.pending = []
        if cfg.method == "paper":
            pole = paper_pole(sp["theta"], sp["rho"], sp["polarity"],
                              max_dtheta_deg=cfg.max_dtheta_deg,
                              min_width_px=cfg.min_width_px, row=cfg.row)
        else:
            weight = (sp["votes"].astype(np.float64) if "votes" in sp.dtype.names
                      else None)
            pole, st.track = robust_pole(sp["theta"].astype(np.int64),
                                         sp["rho"].astype(np.int64),
                                         sp["t"] - st.slot * cfg.slot_us, sp["polarity"],
                                         cfg, st.track, st.slot, weight)
        rec = np.empty(0 if pole is None else 1, POLE_DTYPE)
        if pole is not None:
            rec["t"] = (st.slot + 1) * cfg.slot_us
            rec["theta"], rec["width"], rec["offset"] = pole
        return rec


def _stack(parts: list) -> np.ndarray:
    if not parts:
        return np.empty(0, POLE_DTYPE)
    return np.concatenate(parts)


def detect_poles(spikes: np.ndarray, config: PoleConfig | None = None) -> np.ndarray:
    """Run a fresh :class:`PoleDetector` over a whole spike array (process + finish)."""
    det = PoleDetector(config)
    return np.concatenate([det.process(spikes), det.finish()])
