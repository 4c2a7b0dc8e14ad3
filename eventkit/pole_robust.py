"""The robust pole method: strongest edge pair, measured drift, a width filter, one-edge mode.

Used by :class:`eventkit.pole.PoleDetector` with ``method="robust"``; see
docs/algorithms.md for the measurements behind each step. Per slot:

1. Lines are extracted per polarity (:func:`eventkit.lines.extract_lines`).
2. Every ON line is paired with every OFF line (:func:`pair_candidates`): lines within
   ``max_dtheta_deg``, mean angle within ``max_tilt_deg`` of vertical, width between
   ``min_width_px`` and ``max_width_px``, centre inside the sensor. Both edges are taken at
   the pair's mean spike time with one common drift (a rigid pole), and the column is moved
   to the slot's end with that measured drift: the pole's image moves up to several px per
   slot, and the drift of this very slot predicts its end better than any track.
3. The pair with the most support (the weaker line's spikes) wins, unless the live track
   has a consistent pair (column within ``gate_column_px·√gap`` of its prediction, width
   within 3σ of its filtered width plus 20 %) at least ``track_preference`` as strong: then
   that one, so that a flicker of clutter does not steal the pole.
4. The track's width is filtered by a constant-rate Kalman filter whose process noise
   grows with the width (``width_process``, relative per slot) against a measurement noise
   of ``width_noise_px``. The filtered width gates the next pairs and stands in where no
   width is measured (steps 5, 6); a pair is reported with its own measured width, whose
   errors, unlike the filter's, are independent from slot to slot.
5. One edge in view (``single_edge``): when the track's prediction puts one edge outside
   the sensor and a line lies within the gate of the other edge, the pole is reported from
   that edge and the track's width, with ``edges = 1``.
6. Nothing seen (``coast_slots``): an established track whose predicted edges both lie in
   view is reported from its prediction for a slot or two, with ``edges = 0``; the track
   itself is not updated.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from eventkit import _pole_kernel as K
from eventkit.events import EVENT_DTYPE
from eventkit.lines import extract_lines, follow_motion, line_column, merge_moving
from eventkit.pole_refine import refine_pair

if TYPE_CHECKING:
    from eventkit.pole import PoleConfig

CAND_FIELDS = ("theta", "width", "column", "strength", "total", "t_mid", "velocity",
               "column_on", "column_off")
"""Columns of :func:`pair_candidates`' array: theta deg, width px (at ``t_mid``), column px
(at the slot's end, or at ``t_mid`` without ``column_at_slot_end``), strength (the weaker
line's support), total support, ``t_mid`` µs from the slot's start, velocity of the column
px per slot (the pair's common drift), and the ON and the OFF edge's columns at ``t_mid``."""
_TH, _W, _COL, _STR, _TOT, _TMID, _VEL, _CON, _COFF = range(9)

SINGLE_EDGE_MIN_HITS = 3
"""Pairs a track must have reported before its width stands in for a missing edge."""

COAST_MIN_HITS = 5
"""Pairs a track must have reported before its prediction stands in for a slot without one."""

SPIKE_RHO_SD_PX = 1.0
"""Scatter of one spike's ρ about its line, px (the network's ±3 px inhibition window and
integer ρ), for the drift's shrinkage."""


@dataclass
class Track:
    """The robust method's track of the pole across slots."""

    slot: int
    """Slot of the last report."""
    column: float
    """Centre column at that slot's end, px."""
    velocity: float
    """Column velocity, px per slot (the last measured drift)."""
    width: np.ndarray
    """Kalman state ``[w, dw/dslot]``, px and px per slot."""
    cov: np.ndarray
    """Its 2x2 covariance."""
    mid: tuple[float, float] = (math.nan, math.nan)
    """The last pair's column at its mean spike time and that time, (px, µs absolute)."""
    single: int = 0
    """Consecutive one-edge reports up to the last one."""
    strength: float = 0.0
    """Support of the weaker edge of the last pair reported."""
    hits: int = 1
    """Pairs reported on this track (a new track has one)."""
    theta: float = 90.0
    """Angle of the last pole reported, deg."""

    def predict(self, slot: int, cfg: PoleConfig) -> tuple[float, np.ndarray, np.ndarray]:
        """Column, width state and covariance predicted for ``slot``."""
        gap = slot - self.slot
        f = np.array([[1.0, gap], [0.0, 1.0]])
        x = f @ self.width
        q = (cfg.width_process * max(float(x[0]), 1.0)) ** 2
        noise = q * np.array([[gap ** 3 / 3, gap ** 2 / 2], [gap ** 2 / 2, gap]])
        return self.column + self.velocity * gap, x, f @ self.cov @ f.T + noise


def new_track(slot: int, column: float, velocity: float, width: float,
              cfg: PoleConfig) -> Track:
    """A track started from one measurement."""
    cov = np.diag([cfg.width_noise_px ** 2, (0.1 * width) ** 2])
    return Track(slot, column, velocity, np.array([width, 0.0]), cov)


def _drift_prior(cfg: PoleConfig) -> float:
    """The shrinkage term added to ``s_tt`` (µs²): a prior of ±``drift_prior_px_s`` on the
    drift against a spike scatter of :data:`SPIKE_RHO_SD_PX`, so that a short burst of
    spikes does not extrapolate far."""
    return (SPIKE_RHO_SD_PX / (cfg.drift_prior_px_s * 1e-6)) ** 2


def pair_candidates(lp: np.ndarray, lm: np.ndarray, cfg: PoleConfig) -> np.ndarray:
    """Every admissible pairing of an ON line with an OFF line, as an (M, 9) array.

    Columns as :data:`CAND_FIELDS`.
    """
    if lp.size == 0 or lm.size == 0:
        return np.empty((0, len(CAND_FIELDS)))
    a, b = lp[:, None], lm[None, :]
    shape = (lp.size, lm.size)
    tc = (a["theta"] + b["theta"]) / 2
    tmid = np.broadcast_to((a["t_mean"] + b["t_mean"]) / 2, shape)
    ra = np.broadcast_to(a["rho"], shape)
    rb = np.broadcast_to(b["rho"], shape)
    beta = np.zeros(shape)
    if cfg.drift_correction:
        # one drift of rho for both edges, pooled from their spikes (px per µs)
        beta = (a["s_tr"] + b["s_tr"]) / (a["s_tt"] + b["s_tt"] + _drift_prior(cfg))
        ra = ra + beta * (tmid - a["t_mean"])
        rb = rb + beta * (tmid - b["t_mean"])
    ca = line_column(np.broadcast_to(a["theta"], shape), ra, cfg.row)
    cb = line_column(np.broadcast_to(b["theta"], shape), rb, cfg.row)
    sin = np.sin(np.deg2rad(tc))
    width = np.abs(ca - cb) * sin
    col = (ca + cb) / 2
    with np.errstate(divide="ignore", invalid="ignore"):  # horizontal pairs are refused below
        vel = beta / sin * cfg.slot_us  # column px per slot
    end = col + vel * (cfg.slot_us - tmid) / cfg.slot_us if cfg.column_at_slot_end else col
    ok = ((np.abs(a["theta"] - b["theta"]) <= cfg.max_dtheta_deg)
          & (np.abs(tc - 90) <= cfg.max_tilt_deg)
          & (width >= cfg.min_width_px) & (width <= cfg.width_limit_px)
          & (col >= 0) & (col <= cfg.sensor_width - 1))
    sup = np.broadcast_to(np.minimum(a["support"], b["support"]), shape)
    tot = np.broadcast_to(a["support"] + b["support"], shape)
    return np.stack([tc[ok], width[ok], end[ok], sup[ok], tot[ok], tmid[ok], vel[ok], ca[ok],
                     cb[ok]], axis=1)


def _strongest(c: np.ndarray, idx: np.ndarray | None = None) -> int:
    """Index of the strongest candidate: strength, then total support, then narrower."""
    if idx is None:
        idx = np.arange(c.shape[0])
    return int(idx[np.lexsort((c[idx, _W], -c[idx, _TOT], -c[idx, _STR]))[0]])


def _consistent(c: np.ndarray, track: Track, slot: int, cfg: PoleConfig) -> np.ndarray:
    pred, x, cov = track.predict(slot, cfg)
    gap = slot - track.slot
    s = float(cov[0, 0]) + cfg.width_noise_px ** 2
    width_gate = 3 * math.sqrt(s) + 0.2 * float(x[0])
    return ((np.abs(c[:, _COL] - pred) <= cfg.gate_column_px * math.sqrt(gap))
            & (np.abs(c[:, _W] - x[0]) <= width_gate))


def _update_width(track: Track, slot: int, width: float, cfg: PoleConfig):
    """Kalman update of the track's width with a measurement; returns (state, cov)."""
    _, x, cov = track.predict(slot, cfg)
    s = float(cov[0, 0]) + cfg.width_noise_px ** 2
    gain = cov[:, 0] / s
    return x + gain * (width - x[0]), cov - np.outer(gain, cov[0, :])


def _line_velocity(line, cfg: PoleConfig) -> float:
    """One line's shrunk drift as a column velocity, px per slot."""
    return float(line["s_tr"] / (line["s_tt"] + _drift_prior(cfg))
                 / math.sin(math.radians(line["theta"])) * cfg.slot_us)


def _single_edge(lines: np.ndarray, track: Track, slot: int, cfg: PoleConfig):
    """The pole from one visible edge and the track's width, or None.

    Returns (theta, width, column, velocity, support).
    """
    pred = track.predict(slot, cfg)[0]
    half = float(track.width[0]) / 2
    left, right = pred - half, pred + half
    last = cfg.sensor_width - 1
    margin = cfg.single_edge_margin_px
    if left < -margin and 0 <= right <= last:
        edge, sign = right, -1.0   # the right edge is seen; the centre lies left of it
    elif 0 <= left <= last and right > last + margin:
        edge, sign = left, 1.0
    else:
        return None
    if lines.size == 0:
        return None
    gap = slot - track.slot
    ok = np.abs(lines["theta"] - 90) <= cfg.max_tilt_deg
    cols = line_column(lines["theta"], lines["rho"], cfg.row)
    ok &= np.abs(cols - edge) <= cfg.gate_column_px * math.sqrt(gap)
    if not ok.any():
        return None
    k = int(np.flatnonzero(ok)[np.argmax(lines["support"][ok])])
    line = lines[k]
    vel = _line_velocity(line, cfg) if cfg.drift_correction else track.velocity
    col = float(cols[k])
    if cfg.column_at_slot_end:
        col += vel * (cfg.slot_us - float(line["t_mean"])) / cfg.slot_us
    return (float(line["theta"]), float(track.width[0]), col + sign * half, vel,
            float(line["support"]))


def robust_pole(theta, rho, t, polarity, cfg: PoleConfig, track: Track | None, slot: int,
                weight=None, events=None):
    """The robust method's pole for one slot, and the updated track.

    Parameters
    ----------
    theta, rho, t, polarity : (N,) ndarray
        The slot's spikes; ``t`` in µs relative to the slot's start.
    weight : (N,) ndarray, optional
        Per-spike weights (see :func:`eventkit.lines.extract_lines`).
    events : tuple (x, y, t, on) of (M,) ndarrays, optional
        The slot's events (``t`` µs from the slot's start), to refine the chosen pair
        (:func:`eventkit.pole_refine.refine_pair`) when ``cfg.refine_events``.

    Returns
    -------
    pole : tuple (theta, width, offset, edges) or None
    track : Track or None
    """
    if track is not None and slot - track.slot > cfg.track_timeout_slots:
        track = None
    kw = dict(cluster_dtheta_deg=cfg.cluster_dtheta_deg, cluster_drho_px=cfg.cluster_drho_px,
              min_support=cfg.min_support, max_lines=cfg.max_lines)
    pos = polarity > 0
    wt = np.ones(theta.size) if weight is None else weight
    lines_p = extract_lines(theta[pos], rho[pos], t[pos], wt[pos], **kw)
    lines_m = extract_lines(theta[~pos], rho[~pos], t[~pos], wt[~pos], **kw)
    if cfg.merge_moving:
        fkw = dict(cluster_dtheta_deg=cfg.cluster_dtheta_deg,
                   cluster_drho_px=cfg.cluster_drho_px)
        lines_p = merge_moving(follow_motion(lines_p, theta[pos], rho[pos], t[pos], wt[pos],
                                             **fkw))
        lines_m = merge_moving(follow_motion(lines_m, theta[~pos], rho[~pos], t[~pos],
                                             wt[~pos], **fkw))
    cand = pair_candidates(lines_p, lines_m, cfg)
    best = _strongest(cand) if cand.shape[0] else None
    floor = cfg.track_preference * cand[best, _STR] if best is not None else 0.0
    if track is not None:
        if best is not None:
            ok = _consistent(cand, track, slot, cfg)
            if ok.any():
                k = _strongest(cand, np.flatnonzero(ok))
                if cand[k, _STR] >= floor:
                    return _report_pair(_refined(cand[k], events, cfg), track, slot, cfg)
        if (cfg.single_edge and track.single < cfg.track_timeout_slots
                and track.hits >= SINGLE_EDGE_MIN_HITS):
            one = _single_edge(np.concatenate([lines_p, lines_m]), track, slot, cfg)
            # a visible edge must beat every pair: a seen pair is better evidence
            if one is not None and (best is None or one[4] >= cand[best, _STR]):
                th, w, col, vel, _ = one
                _, _, cov = track.predict(slot, cfg)
                # the width is held, not extrapolated: nothing measures it now
                return (th, w, col, 1), Track(slot, col, vel, np.array([w, 0.0]), cov,
                                              single=track.single + 1, hits=track.hits,
                                              strength=track.strength, theta=th)
    if best is None:
        return _coasted(track, slot, cfg), track
    if track is not None and cand[best, _STR] < cfg.replace_ratio * track.strength:
        # a weak pair elsewhere does not end a strong track at once
        return _coasted(track, slot, cfg), track
    return _report_pair(_refined(cand[best], events, cfg), None, slot, cfg)


def _coasted(track: Track | None, slot: int, cfg: PoleConfig):
    """The track's predicted pole for a slot without evidence, or None (step 6)."""
    if (track is None or track.hits < COAST_MIN_HITS
            or not 0 < slot - track.slot <= cfg.coast_slots):
        return None
    col = track.predict(slot, cfg)[0]
    half = float(track.width[0]) / 2
    if col - half < 0 or col + half > cfg.sensor_width - 1:
        return None
    return (track.theta, float(track.width[0]), col, 0)


def _refined(c: np.ndarray, events, cfg: PoleConfig) -> np.ndarray:
    """The candidate with its edges refitted to the events, or as it is."""
    if events is None or not cfg.refine_events:
        return c
    vel = c[_VEL] / cfg.slot_us
    fit = refine_pair(*events, c[_CON], c[_COFF], c[_TH], c[_TMID], vel, cfg)
    if fit is None:
        return c
    c_on, c_off, vel = fit
    out = c.copy()
    out[_CON], out[_COFF], out[_VEL] = c_on, c_off, vel * cfg.slot_us
    out[_W] = abs(c_on - c_off) * math.sin(math.radians(c[_TH]))
    mid = (c_on + c_off) / 2
    out[_COL] = (mid + vel * (cfg.slot_us - c[_TMID]) if cfg.column_at_slot_end else mid)
    return out


def _plausible_velocity(vel: float, track: Track, slot: int, cfg: PoleConfig) -> float:
    """A pair's drift, kept within ``max_accel_px_s2`` of the track's velocity.

    A slot with a handful of spikes per line (where a sweep reverses, few events come) can
    measure a drift of thousands of px/s from the ±3 px scatter of its spikes; extrapolated
    to the slot's end it puts the column tens of px off."""
    limit = cfg.max_accel_px_s2 * (cfg.slot_us * 1e-6) ** 2 * (slot - track.slot)
    return min(max(vel, track.velocity - limit), track.velocity + limit)


def _report_pair(c: np.ndarray, track: Track | None, slot: int, cfg: PoleConfig):
    vel, width, t_mid = float(c[_VEL]), float(c[_W]), float(c[_TMID])
    col_mid = float(c[_COL]) - (vel * (cfg.slot_us - t_mid) / cfg.slot_us
                                if cfg.column_at_slot_end else 0.0)
    mid = (col_mid, slot * cfg.slot_us + t_mid)
    if not cfg.drift_correction:  # no measured drift: the motion between the last reports
        recent = track is not None and slot - track.slot <= 2 and math.isfinite(track.mid[0])
        vel = ((col_mid - track.mid[0]) / (mid[1] - track.mid[1]) * cfg.slot_us if recent
               else 0.0)
    if track is not None and cfg.drift_correction:
        vel = _plausible_velocity(vel, track, slot, cfg)
    col = col_mid + (vel * (cfg.slot_us - t_mid) / cfg.slot_us
                     if cfg.column_at_slot_end else 0.0)
    if track is None:
        track = new_track(slot, col, vel, width, cfg)
    else:
        x, cov = _update_width(track, slot, width, cfg)
        track = Track(slot, col, vel, x, cov, hits=track.hits + 1)
    track.mid = mid
    track.strength = float(c[_STR])
    track.theta = float(c[_TH])
    # the slot's own width, not the filter's: its errors are independent from slot to
    # slot, which the depth fit needs (docs/algorithms.md, pole step 5)
    return (float(c[_TH]), width, col, 2), track


# --------------------------------------------------------------------------------------
# The same method by the kernels of eventkit._pole_kernel
# --------------------------------------------------------------------------------------

_NO_WEIGHT = np.empty(0)
_NO_EVENTS = tuple(np.empty(0, EVENT_DTYPE)[f] for f in ("x", "y", "t", "p"))
"""No events, typed as a slot's events are (one compiled kernel for both)."""


@functools.cache
def kernel_params(cfg: PoleConfig) -> np.ndarray:
    """``cfg``'s scalars as :func:`eventkit._pole_kernel.robust_slot_kernel` reads them
    (``K.P_*``), the derived ones computed as the reference computes them."""
    p = np.empty(K.N_PARAMS)
    p[[K.P_ROW, K.P_SLOT_US, K.P_MAX_DTHETA, K.P_MIN_WIDTH, K.P_WIDTH_LIMIT, K.P_MAX_TILT,
       K.P_SENSOR_W, K.P_RT, K.P_RR, K.P_MIN_SUPPORT, K.P_MAX_LINES]] = (
        cfg.row, cfg.slot_us, cfg.max_dtheta_deg, cfg.min_width_px, cfg.width_limit_px,
        cfg.max_tilt_deg, cfg.sensor_width, cfg.cluster_dtheta_deg, cfg.cluster_drho_px,
        float(cfg.min_support), cfg.max_lines)
    p[[K.P_PRIOR, K.P_GATE, K.P_PREFERENCE, K.P_REPLACE, K.P_NOISE2, K.P_SINGLE_EDGE,
       K.P_TIMEOUT, K.P_MARGIN, K.P_ACCEL, K.P_MERGE]] = (
        _drift_prior(cfg), cfg.gate_column_px, cfg.track_preference, cfg.replace_ratio,
        cfg.width_noise_px ** 2, cfg.single_edge, cfg.track_timeout_slots,
        cfg.single_edge_margin_px, cfg.max_accel_px_s2 * (cfg.slot_us * 1e-6) ** 2,
        cfg.merge_moving)
    p[[K.P_REFINE, K.P_REFINE_WINDOW, K.P_INNER_FRAC, K.P_MIN_EVENTS, K.P_MAX_SLOPE,
       K.P_DRIFT, K.P_COL_END, K.P_COAST]] = (
        cfg.refine_events, cfg.refine_window_px, cfg.refine_inner_frac,
        cfg.refine_min_events, math.tan(math.radians(cfg.max_tilt_deg)),
        cfg.drift_correction, cfg.column_at_slot_end, cfg.coast_slots)
    p.flags.writeable = False
    return p


@functools.cache
def kernels_match_numpy() -> bool:
    """Whether the kernels' sin and cos are NumPy's and libm's, bit for bit, on this
    machine (NumPy may use its own SIMD routines); where not, the reference runs."""
    x = np.deg2rad(np.linspace(0.0, 180.0, 4001) + 1e-3 * np.arange(4001) % 0.37)
    s, c = K.trig_kernel(x)
    return bool(np.array_equal(s, np.sin(x)) and np.array_equal(c, np.cos(x))
                and s.tolist() == [math.sin(v) for v in x.tolist()])


def event_columns(events, t0: int) -> tuple:
    """A slot's events ``(x, y, t, p)``, of any numeric dtypes, as :func:`robust_pole` takes
    them: float64 columns and rows, µs from ``t0``, and ON as True."""
    x, y, t, p = (np.asarray(e) for e in events)
    return (x.astype(np.float64), y.astype(np.float64), (t - t0).astype(np.float64), p != 0)


def _exact(weight: np.ndarray) -> bool:
    """Whether :func:`eventkit.lines.extract_lines` runs its kernel on these weights."""
    return bool(np.all(weight == np.round(weight)) and np.all(np.abs(weight) < 2**40))


def _track_args(track: Track | None, slot: int, cfg: PoleConfig):
    """The kernel's ``trk`` (``K.T_*``) and the predicted covariance (None without track)."""
    if track is None:
        return np.zeros(K.N_TRACK), None
    pred, x, cov = track.predict(slot, cfg)
    trk = np.array([1.0, slot - track.slot, track.column, track.velocity, track.width[0],
                    track.single, track.strength, track.hits, track.theta, track.mid[0],
                    track.mid[1], pred, x[0], x[1], cov[0, 0], cov[0, 1], cov[1, 0],
                    cov[1, 1]])
    return trk, cov


def _track_of(out: np.ndarray, track: Track | None, cov, slot: int,
              cfg: PoleConfig) -> Track | None:
    """The track after the slot, from the kernel's ``out``."""
    action = int(out[K.O_ACTION])
    if action == K.KEEP:
        return track
    col, vel = float(out[K.O_COL]), float(out[K.O_VEL])
    if action == K.SINGLE:
        w, th = float(out[K.O_WIDTH]), float(out[K.O_THETA])
        return Track(slot, col, vel, np.array([w, 0.0]), cov, single=track.single + 1,
                     hits=track.hits, strength=track.strength, theta=th)
    if action == K.NEW:
        new = new_track(slot, col, vel, float(out[K.O_X0]), cfg)
    else:
        new = Track(slot, col, vel, out[[K.O_X0, K.O_X1]].copy(),
                    out[[K.O_C00, K.O_C01, K.O_C10, K.O_C11]].reshape(2, 2),
                    hits=track.hits + 1)
    new.mid = (float(out[K.O_MID0]), float(out[K.O_MID1]))
    new.strength = float(out[K.O_STRENGTH])
    new.theta = float(out[K.O_TRACK_THETA])
    return new


def robust_pole_fast(theta, rho, t, polarity, cfg: PoleConfig, track: Track | None,
                     slot: int, weight=None, events=None, *, t0: int = 0,
                     events_t0: int = 0):
    """:func:`robust_pole` by the kernels of :mod:`eventkit._pole_kernel`: the same pole
    and track, bit for bit.

    Parameters as :func:`robust_pole`, but ``t`` may be absolute: ``t - t0`` is the time
    from the slot's start (likewise the events' ``t - events_t0``), and the arrays may have
    any integer (spikes) or numeric (events) dtype. Weights that are not all integers, and
    machines whose NumPy computes sin or cos unlike the kernels, get the reference.
    """
    if (weight is not None and not _exact(weight)) or not kernels_match_numpy():
        if events is not None:
            events = event_columns(events, events_t0)
        return robust_pole(np.asarray(theta, np.int64), np.asarray(rho, np.int64),
                           np.asarray(t) - t0, polarity, cfg, track, slot, weight, events)
    if track is not None and slot - track.slot > cfg.track_timeout_slots:
        track = None
    trk, cov = _track_args(track, slot, cfg)
    out = np.empty(K.N_OUT)
    ex, ey, et, ep = _NO_EVENTS if events is None else events
    K.robust_slot_kernel(theta, rho, t, polarity, _NO_WEIGHT if weight is None else weight,
                         t0, ex, ey, et, ep, events_t0, slot, kernel_params(cfg), trk, out)
    pole = None
    if out[K.O_POLE]:
        pole = (float(out[K.O_THETA]), float(out[K.O_WIDTH]), float(out[K.O_OFFSET]),
                int(out[K.O_EDGES]))
    return pole, _track_of(out, track, cov, slot, cfg)
