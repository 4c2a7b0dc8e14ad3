"""The robust pole method's pieces: the track, candidate edge pairs, the refit, the report.

Used by :mod:`eventkit.perception.pole.target` (the decision) for
:class:`eventkit.perception.pole.detector.PoleDetector` with ``method="robust"``; see
docs/algorithms.md for the measurements behind each step. Per slot:

1. Lines are extracted per polarity (:func:`eventkit.perception.lines.extract_lines`).
2. Every ON line is paired with every OFF line (:func:`pair_candidates`): lines within
   ``max_dtheta_deg``, mean angle within ``max_tilt_deg`` of vertical, width between
   ``min_width_px`` and ``max_width_px``, centre inside the sensor. Both edges are taken at
   the pair's mean spike time with one common drift (a rigid pole), and the column is moved
   to the slot's end with that measured drift: the pole's image moves up to several px per
   slot, and the drift of this very slot predicts its end better than any track.
3. Which pair is the target is decided by :mod:`eventkit.perception.pole.target` (the first lock,
   its confirmation, keeping it against look-alikes, re-acquisition); this module holds
   the pieces it decides with: the track, the candidates, the refit and the report.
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

from eventkit.perception.lines import line_column
from eventkit.perception.pole import _robust_kernel as K
from eventkit.perception.pole.refine import refine_pair

if TYPE_CHECKING:
    from eventkit.perception.pole.config import PoleConfig

CAND_FIELDS = ("theta", "width", "column", "strength", "total", "t_mid", "velocity",
               "column_on", "column_off")
"""Columns of :func:`pair_candidates`' array: theta deg, width px (at ``t_mid``), column px
(at the slot's end, or at ``t_mid`` without ``column_at_slot_end``), strength (the weaker
line's support), total support, ``t_mid`` µs from the slot's start, velocity of the column
px per slot (the pair's common drift), and the ON and the OFF edge's columns at ``t_mid``."""
C_TH, C_W, C_COL, C_STR, C_TOT, C_TMID, C_VEL, C_CON, C_COFF = range(9)
"""Column indices of a candidate, in :data:`CAND_FIELDS` order."""

COAST_MIN_HITS = 5
"""Pairs a track must have reported before its prediction stands in for a slot without one."""

REFIT_MAX_WIDTH_PX = 3.0
REFIT_MAX_WIDTH_FRAC = 0.4
"""A refit whose width differs from the pair's by more than the larger of these (px, share
of the width) is refused: its windows caught another object's edges."""

IDENTITY_WIDTH_RATES = (0.1, 0.3)
"""Weight of a new pair in :attr:`Track.identity_width`, (narrower, wider) than it (ours: the
approach widens the target, up to 8 % a slot in the demo's synthetic run, while a look-alike
standing behind it is narrower; the slow side is a time constant of 20 slots, 1 s)."""

SPAN_FORGET_PX = 0.5
"""How fast a track's swept span (:attr:`Track.span`) forgets, px per slot (ours: the head's
swing crosses ±38 px in 1.6 s, about 2.5 px per slot, so a span outlives a few swings)."""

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
    identity_width: float = math.nan
    """The target's width averaged slowly over its pairs, px (:data:`IDENTITY_WIDTH_RATES`):
    a pair much narrower or wider than this is another object, however slowly the width
    filter would follow it."""
    span: tuple[float, float] = (math.nan, math.nan)
    """The columns the track has swept lately, (lowest, highest) px: each report widens it
    to its column, and each slot narrows it by :data:`SPAN_FORGET_PX` toward the column
    (where a lost target comes back: the head's swing carries it across this range)."""

    def predict(self, slot: int, cfg: PoleConfig) -> tuple[float, np.ndarray, np.ndarray]:
        """Column, width state and covariance predicted for ``slot`` (the arrays are the
        track's own until it changes: do not write to them)."""
        memo = self.__dict__.get("_predicted")
        if memo is not None and memo[0] == slot and memo[1] is cfg:
            return memo[2]
        gap = slot - self.slot
        f = np.array([[1.0, gap], [0.0, 1.0]])
        x = f @ self.width
        q = (cfg.width_process * max(float(x[0]), 1.0)) ** 2
        noise = q * np.array([[gap ** 3 / 3, gap ** 2 / 2], [gap ** 2 / 2, gap]])
        out = (self.column + self.velocity * gap, x, f @ self.cov @ f.T + noise)
        # the slot's decision asks for it several times (gates, update, one-edge report)
        self.__dict__["_predicted"] = (slot, cfg, out)
        return out


def swept(track: Track, slot: int, column: float) -> tuple[float, float]:
    """The track's :attr:`Track.span` after a report at ``column`` in ``slot``."""
    lo, hi = track.span
    if not math.isfinite(lo):
        lo = hi = track.column
    shrink = SPAN_FORGET_PX * (slot - track.slot)
    lo, hi = min(lo + shrink, track.column), max(hi - shrink, track.column)
    return min(lo, column), max(hi, column)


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
    ca = line_column(np.broadcast_to(a["theta"], shape), ra, cfg.row_px)
    cb = line_column(np.broadcast_to(b["theta"], shape), rb, cfg.row_px)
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


def strongest(c: np.ndarray, idx: np.ndarray | None = None) -> int:
    """Index of the strongest candidate: strength, then total support, then narrower."""
    if idx is None:
        idx = np.arange(c.shape[0])
    return int(idx[np.lexsort((c[idx, C_W], -c[idx, C_TOT], -c[idx, C_STR]))[0]])


def _update_width(track: Track, slot: int, width: float, cfg: PoleConfig):
    """Kalman update of the track's width with a measurement; returns (state, cov)."""
    _, x, cov = track.predict(slot, cfg)
    s = float(cov[0, 0]) + cfg.width_noise_px ** 2
    gain = cov[:, 0] / s
    return x + gain * (width - x[0]), cov - np.outer(gain, cov[0, :])


def line_velocity(line, cfg: PoleConfig) -> float:
    """One line's shrunk drift as a column velocity, px per slot."""
    return float(line["s_tr"] / (line["s_tt"] + _drift_prior(cfg))
                 / math.sin(math.radians(line["theta"])) * cfg.slot_us)


def coasted(track: Track | None, slot: int, cfg: PoleConfig):
    """The track's predicted pole for a slot without evidence, or None (step 6)."""
    if (track is None or track.hits < COAST_MIN_HITS
            or not 0 < slot - track.slot <= cfg.coast_slots):
        return None
    col = track.predict(slot, cfg)[0]
    half = float(track.width[0]) / 2
    if col - half < 0 or col + half > cfg.sensor_width - 1:
        return None
    return (track.theta, float(track.width[0]), col, 0)


def refined(c: np.ndarray, events, cfg: PoleConfig) -> np.ndarray:
    """The candidate with its edges refitted to the events, or as it is."""
    if events is None or not cfg.refine_events:
        return c
    vel = c[C_VEL] / cfg.slot_us
    fit = refine_pair(*events, c[C_CON], c[C_COFF], c[C_TH], c[C_TMID], vel, cfg)
    if fit is None:
        return c
    c_on, c_off, vel = fit
    out = c.copy()
    out[C_CON], out[C_COFF], out[C_VEL] = c_on, c_off, vel * cfg.slot_us
    out[C_W] = abs(c_on - c_off) * math.sin(math.radians(c[C_TH]))
    if abs(out[C_W] - c[C_W]) > max(REFIT_MAX_WIDTH_PX, REFIT_MAX_WIDTH_FRAC * c[C_W]):
        return c  # the fit left the pair for other edges (a look-alike just behind it)
    mid = (c_on + c_off) / 2
    out[C_COL] = (mid + vel * (cfg.slot_us - c[C_TMID]) if cfg.column_at_slot_end else mid)
    return out


def plausible_velocity(vel: float, track: Track, slot: int, cfg: PoleConfig) -> float:
    """A pair's drift, kept within ``max_accel_px_s2`` of the track's velocity.

    A slot with a handful of spikes per line (where a sweep reverses, few events come) can
    measure a drift of thousands of px/s from the ±3 px scatter of its spikes; extrapolated
    to the slot's end it puts the column tens of px off."""
    limit = cfg.max_accel_px_s2 * (cfg.slot_us * 1e-6) ** 2 * (slot - track.slot)
    return min(max(vel, track.velocity - limit), track.velocity + limit)


def report_pair(c: np.ndarray, track: Track | None, slot: int, cfg: PoleConfig):
    vel, width, t_mid = float(c[C_VEL]), float(c[C_W]), float(c[C_TMID])
    col_mid = float(c[C_COL]) - (vel * (cfg.slot_us - t_mid) / cfg.slot_us
                                if cfg.column_at_slot_end else 0.0)
    mid = (col_mid, slot * cfg.slot_us + t_mid)
    if not cfg.drift_correction:  # no measured drift: the motion between the last reports
        recent = track is not None and slot - track.slot <= 2 and math.isfinite(track.mid[0])
        vel = ((col_mid - track.mid[0]) / (mid[1] - track.mid[1]) * cfg.slot_us if recent
               else 0.0)
    if track is not None and cfg.drift_correction:
        vel = plausible_velocity(vel, track, slot, cfg)
    col = col_mid + (vel * (cfg.slot_us - t_mid) / cfg.slot_us
                     if cfg.column_at_slot_end else 0.0)
    if track is None:
        track = new_track(slot, col, vel, width, cfg)
    else:
        x, cov = _update_width(track, slot, width, cfg)
        span = swept(track, slot, col)
        ident = track.identity_width
        rate = IDENTITY_WIDTH_RATES[width > ident]
        ident = width if not math.isfinite(ident) else ident + rate * (width - ident)
        track = Track(slot, col, vel, x, cov, hits=track.hits + 1, span=span,
                      identity_width=ident)
    track.mid = mid
    track.strength = float(c[C_STR])
    track.theta = float(c[C_TH])
    # the slot's own width, not the filter's: its errors are independent from slot to
    # slot, which the depth fit needs (docs/algorithms.md, pole step 5)
    return (float(c[C_TH]), width, col, 2), track


# --------------------------------------------------------------------------------------
# The same method by the kernels of eventkit.perception.pole._robust_kernel
# --------------------------------------------------------------------------------------

def kernel_params(cfg: PoleConfig) -> np.ndarray:
    """``cfg``'s scalars as :func:`eventkit.perception.pole._robust_kernel.slot_candidates_kernel`
    reads them (``K.P_*``), the derived ones computed as the reference computes them."""
    return _kernel_params(cfg, cfg.camera)  # a config's equality ignores its camera


@functools.cache
def _kernel_params(cfg: PoleConfig, camera) -> np.ndarray:
    p = np.empty(K.N_PARAMS)
    p[[K.P_ROW, K.P_SLOT_US, K.P_MAX_DTHETA, K.P_MIN_WIDTH, K.P_WIDTH_LIMIT, K.P_MAX_TILT,
       K.P_SENSOR_W, K.P_RT, K.P_RR, K.P_MIN_SUPPORT, K.P_MAX_LINES]] = (
        cfg.row_px, cfg.slot_us, cfg.max_dtheta_deg, cfg.min_width_px, cfg.width_limit_px,
        cfg.max_tilt_deg, cfg.sensor_width, cfg.cluster_dtheta_deg, cfg.cluster_drho_px,
        float(cfg.min_support), cfg.max_lines)
    p[[K.P_PRIOR, K.P_MERGE, K.P_DRIFT, K.P_COL_END]] = (
        _drift_prior(cfg), cfg.merge_moving, cfg.drift_correction, cfg.column_at_slot_end)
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
    """A slot's events ``(x, y, t, p)``, of any numeric dtypes, as :func:`robust_pole_reference`
    takes
    them: float64 columns and rows, µs from ``t0``, and ON as True."""
    x, y, t, p = (np.asarray(e) for e in events)
    return (x.astype(np.float64), y.astype(np.float64), (t - t0).astype(np.float64), p != 0)
