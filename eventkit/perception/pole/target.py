"""Which edge pair is the target: the first lock, what keeps it, and re-acquisition.

The robust pole method (:mod:`eventkit.perception.pole.robust`) turns one slot's spikes into
candidate
edge pairs; this module decides, slot by slot, which of them is *the* pole the robot follows,
so that a look-alike that is briefly stronger, passes behind the target or enters the view
does not take the track. The rules (measured in docs/algorithms.md, "Target identity"):

1. **First lock.** Without a track, a candidate is pole-like with at least
   ``acquire_min_share`` of the strongest's support and edges that are each other's nearest
   strong line of the other polarity; of those whose weaker edge's events cover at least
   ``acquire_extent_share`` of the tallest one's image rows (a pole spans the view, a box or
   a short cylinder does not), the one nearest the view's centre column starts a tentative
   track.
2. **Confirmation.** A tentative track is updated only by the pair the first-lock rule picks
   (``confirm_by_acquisition``); after ``confirm_hits`` pairs it is the target (*locked*).
3. **Keeping it.** A locked track takes the strongest pair consistent with its prediction
   (column gate, width gate, and a width near its slow identity width), however strong any
   other pair is; inconsistent pairs never replace it. Without a consistent pair it is
   measured from one edge and its width when the other edge is out of view, or by a pair
   between its last column and its prediction of about its width (:func:`same_object`);
   otherwise it coasts for ``coast_slots``, then waits.
4. **Re-acquisition.** A locked track that has seen nothing for ``track_timeout_slots`` keeps
   its identity for ``memory_s``: only a pair within the columns it swept lately, widened by
   ``reacquire_gate_px``, and of a width within ``reacquire_width_frac`` of its own
   re-acquires it, never the strongest pair. After that the first lock starts again.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from eventkit.perception.lines import (
    LINE_DTYPE,
    extract_lines,
    follow_motion,
    line_column,
    merge_moving,
)
from eventkit.perception.pole import _robust_kernel as K
from eventkit.perception.pole.robust import (
    C_COFF,
    C_COL,
    C_CON,
    C_STR,
    C_TH,
    C_TMID,
    C_VEL,
    C_W,
    Track,
    coasted,
    event_columns,
    kernel_params,
    kernels_match_numpy,
    line_velocity,
    pair_candidates,
    plausible_velocity,
    refined,
    report_pair,
    strongest,
    swept,
)

if TYPE_CHECKING:
    from eventkit.perception.pole.config import PoleConfig

SINGLE_EDGE_MIN_HITS = 3
"""Pairs a track must have reported before its width stands in for a missing edge."""

SAME_OBJECT_WIDTHS = 1.5
"""Column gate of :func:`same_object` in widths of the target (at least
``reacquire_gate_px``): a look-alike beside the target stands off it by its distance over
the target's diameter, 10 widths for 1 m and a 0.1 m pole."""

EXTENT_BAND_PX = 8
"""Height of the row bands in which an edge's vertical extent is counted, px."""


# --------------------------------------------------------------------------------------
# Gates
# --------------------------------------------------------------------------------------


def is_locked(track: Track | None, cfg: PoleConfig) -> bool:
    """Whether ``track`` is the confirmed target (rule 2)."""
    return track is not None and track.hits >= cfg.confirm_hits


def is_lost(track: Track, slot: int, cfg: PoleConfig) -> bool:
    """Whether a track has seen nothing for longer than ``track_timeout_slots``."""
    return slot - track.slot > cfg.track_timeout_slots


def alive(track: Track | None, slot: int, cfg: PoleConfig) -> Track | None:
    """``track`` if it still counts at ``slot``: a tentative one until its timeout, a locked
    one until ``memory_s`` has passed (rule 4)."""
    if track is None:
        return None
    gap = slot - track.slot
    limit = cfg.memory_slots if is_locked(track, cfg) else cfg.track_timeout_slots
    return track if gap <= limit else None


def gates(track: Track, slot: int, cfg: PoleConfig) -> tuple[float, float, float, float]:
    """The track's predicted column and width at ``slot`` and their gates, px.

    Within ``track_timeout_slots`` the column is extrapolated with the track's velocity and
    gated by ``gate_column_px·√gap``, the width by three standard deviations of the width
    filter plus 20 %; after that (a lost target) the columns the track swept lately
    (:attr:`~eventkit.perception.pole.robust.Track.span`, clipped to the sensor) widened by
    ``reacquire_gate_px`` either side, and the last width within ``reacquire_width_frac`` of
    it: the head's swing reverses within a few slots, so a velocity says nothing about where
    the target comes back, but it comes back within the range the swing carried it over.
    """
    gap = slot - track.slot
    if not is_lost(track, slot, cfg):
        pred, x, cov = track.predict(slot, cfg)
        s = float(cov[0, 0]) + cfg.width_noise_px ** 2
        return (pred, float(x[0]), cfg.gate_column_px * math.sqrt(gap),
                3 * math.sqrt(s) + 0.2 * float(x[0]))
    lo, hi = swept(track, track.slot, track.column)
    lo, hi = max(lo, 0.0), min(hi, cfg.sensor_width - 1.0)
    width = _identity_width(track)
    return ((lo + hi) / 2, width, (hi - lo) / 2 + cfg.reacquire_gate_px,
            cfg.reacquire_width_frac * width)


def _identity_width(track: Track) -> float:
    """The track's slow identity width, or its filtered width before it has one."""
    w = track.identity_width
    return w if math.isfinite(w) else float(track.width[0])


def _identity_gates(track: Track, cfg: PoleConfig) -> tuple[float, float]:
    """The identity width and the wide column gate that still says "the same object", px."""
    width = _identity_width(track)
    return width, max(cfg.reacquire_gate_px, SAME_OBJECT_WIDTHS * width)


def consistent(cand: np.ndarray, track: Track, slot: int, cfg: PoleConfig) -> np.ndarray:
    """Which candidates lie within the track's column and width gates (for a lost target
    the wide ones of :func:`same_object`)."""
    if is_lost(track, slot, cfg):
        return same_object(cand, track, slot, cfg)
    pred, width, col_gate, width_gate = gates(track, slot, cfg)
    ok = (np.abs(cand[:, C_COL] - pred) <= col_gate) & (np.abs(cand[:, C_W] - width) <= width_gate)
    if is_locked(track, cfg):
        # the filter's gate widens with its rate's doubt; the target's width does not jump
        ok &= _similar_width(cand[:, C_W], _identity_width(track), cfg.reacquire_width_frac)
    return ok


def _similar_width(w: np.ndarray, width: float, frac: float) -> np.ndarray:
    """``w`` within a factor ``1 + frac`` of ``width``, either way, give or take the
    measurement noise of a narrow pole (0.5 px)."""
    return (w * (1 + frac) + 0.5 >= width) & (w <= width * (1 + frac) + 0.5)


def same_object(cand: np.ndarray, track: Track, slot: int, cfg: PoleConfig) -> np.ndarray:
    """Which candidates lie within the wide gates about the track's prediction: where the
    narrow gates miss (a prediction off after a swing's reversal) but the pair overlaps the
    target's place and has about its width."""
    pred, width, col_gate, _ = gates(track, slot, cfg)
    lo = hi = pred
    if not is_lost(track, slot, cfg):
        # between where it was and where its velocity puts it: a velocity measured where
        # the swing reverses can be far off
        lo, hi = min(pred, track.column), max(pred, track.column)
        width, col_gate = _identity_gates(track, cfg)
    col = cand[:, C_COL]
    return ((col >= lo - col_gate) & (col <= hi + col_gate)
            & _similar_width(cand[:, C_W], width, cfg.reacquire_width_frac))


# --------------------------------------------------------------------------------------
# The first lock
# --------------------------------------------------------------------------------------


def edge_extents(events, columns, theta, t_mid, vel_px_per_us, on: bool,
                 cfg: PoleConfig) -> np.ndarray:
    """Share of the image's row bands (:data:`EXTENT_BAND_PX` rows each) in which events of
    polarity ``on`` lie within ``refine_window_px`` of each edge's sheet.

    ``events``: ``(x, y, t, on)`` float columns, ``t`` µs from the slot's start
    (:func:`eventkit.perception.pole.robust.event_columns`); ``columns``, ``theta`` (deg), ``t_mid``
    (µs) and ``vel_px_per_us``: (E,) arrays, each edge's column at ``cfg.row_px`` and time
    ``t_mid``, its angle and drift.

    Examples
    --------
    >>> from eventkit.perception.pole.config import PoleConfig
    >>> y = np.arange(128.0)                         # one event per row at x = 40
    >>> ev = (np.full(128, 40.0), y, np.zeros(128), np.ones(128, bool))
    >>> edge_extents(ev, [40.0, 60.0], [90.0, 90.0], [0.0, 0.0], [0.0, 0.0], True,
    ...              PoleConfig()).tolist()
    [1.0, 0.0]
    """
    x, y, t, p = events
    sel = p == on
    x, y, t = x[sel], y[sel], t[sel]
    theta = np.asarray(theta, np.float64)
    slope = np.where(theta % 180 != 0, -1.0 / np.tan(np.deg2rad(theta)), 0.0)
    r = (x[None, :] - np.asarray(columns, np.float64)[:, None]
         - slope[:, None] * (y[None, :] - cfg.row_px)
         - np.asarray(vel_px_per_us, np.float64)[:, None]
         * (t[None, :] - np.asarray(t_mid, np.float64)[:, None]))
    n_bands = max(1, -(-cfg.sensor_height // EXTENT_BAND_PX))
    band = np.clip((y // EXTENT_BAND_PX).astype(np.int64), 0, n_bands - 1)
    hit = np.zeros((theta.size, n_bands), bool)
    edge, k = np.nonzero(np.abs(r) <= cfg.refine_window_px)
    hit[edge, band[k]] = True
    return hit.sum(axis=1) / n_bands


def extents(cand: np.ndarray, idx: np.ndarray, events, cfg: PoleConfig) -> np.ndarray:
    """The weaker (or, with ``acquire_extent_edge="stronger"``, the stronger) edge's
    :func:`edge_extents` of each candidate ``idx``."""
    c = cand[idx]
    args = (c[:, C_TH], c[:, C_TMID], c[:, C_VEL] / cfg.slot_us)
    pick = np.maximum if cfg.acquire_extent_edge == "stronger" else np.minimum
    return pick(edge_extents(events, c[:, C_CON], *args, True, cfg),
                edge_extents(events, c[:, C_COFF], *args, False, cfg))


def acquire(cand: np.ndarray, lines_p: np.ndarray, lines_m: np.ndarray, events,
            cfg: PoleConfig) -> int:
    """The candidate the first lock takes (rule 1); ``cand`` must not be empty.

    ``lines_p``, ``lines_m``: the slot's ON and OFF lines; a pair whose edges are not each
    other's nearest strong line of the other polarity (:func:`_mutual`) is passed over
    while others remain."""
    best = strongest(cand)
    floor = cfg.acquire_min_share * cand[best, C_STR]
    pool = np.flatnonzero(cand[:, C_STR] >= floor)
    pool = _keep_any(pool, _mutual(cand[pool], lines_p[lines_p["support"] >= floor],
                                   lines_m[lines_m["support"] >= floor], cfg))
    if events is not None and pool.size > 1:
        ext = extents(cand, pool, events, cfg)
        pool = pool[ext >= cfg.acquire_extent_share * ext.max()]
    centre = (cfg.sensor_width - 1) / 2
    # nearest the centre; ties to the stronger, as strongest orders them
    order = np.lexsort((cand[pool, C_W], -cand[pool, C_STR],
                        np.abs(cand[pool, C_COL] - centre)))
    return int(pool[order[0]])


def _keep_any(idx: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``idx[keep]``, or ``idx`` if that would leave nothing."""
    return idx[keep] if keep.any() else idx


def _mutual(c: np.ndarray, lines_p: np.ndarray, lines_m: np.ndarray,
            cfg: PoleConfig) -> np.ndarray:
    """Which candidates pair edges that are each other's nearest line of the other
    polarity: no ON line nearer the OFF edge, and no OFF line nearer the ON edge, by more
    than a pixel. A pole's two edges are; a pair of one object's edge with another's is
    not."""
    d = np.abs(c[:, C_CON] - c[:, C_COFF]) - 1
    ok = np.ones(c.shape[0], bool)
    for lines, edge in ((lines_p, C_COFF), (lines_m, C_CON)):
        if lines.size:
            col = line_column(lines["theta"], lines["rho"], cfg.row_px)
            ok &= np.min(np.abs(col[None, :] - c[:, edge, None]), axis=1) >= d
    return ok


# --------------------------------------------------------------------------------------
# One edge
# --------------------------------------------------------------------------------------


def single_edge(lines: np.ndarray, track: Track, slot: int, cfg: PoleConfig, *,
                weak: bool = False):
    """The pole from one edge and the track's width (rule 3), or None.

    The other edge must lie ``single_edge_margin_px`` outside the sensor; with ``weak``
    (a locked track measured within ``coast_slots``, both predicted edges in view, no pair
    this slot) a line within ``weak_edge_gate_px`` of either predicted edge stands for the
    pole. Returns (theta, width, column, velocity, support)."""
    pred, _, col_gate, _ = gates(track, slot, cfg)
    half = float(track.width[0]) / 2
    left, right = pred - half, pred + half
    last = cfg.sensor_width - 1
    margin = cfg.single_edge_margin_px
    if weak:
        if not (slot - track.slot <= cfg.coast_slots and 0 <= left and right <= last):
            return None
        gate = cfg.weak_edge_gate_px
        edges = ((left, 1.0, gate), (right, -1.0, gate))
    elif left < -margin and 0 <= right <= last:
        edges = ((right, -1.0, col_gate),)   # the right edge is seen; the centre left of it
    elif 0 <= left <= last and right > last + margin:
        edges = ((left, 1.0, col_gate),)
    else:
        return None
    if lines.size == 0:
        return None
    upright = np.abs(lines["theta"] - 90) <= cfg.max_tilt_deg
    cols = line_column(lines["theta"], lines["rho"], cfg.row_px)
    found = None
    for edge, sign, gate in edges:
        ok = upright & (np.abs(cols - edge) <= gate)
        if not ok.any():
            continue
        k = int(np.flatnonzero(ok)[np.argmax(lines["support"][ok])])
        if found is None or lines["support"][k] > lines["support"][found[0]]:
            found = (k, sign)
    if found is None:
        return None
    k, sign = found
    line = lines[k]
    vel = track.velocity
    if cfg.drift_correction:
        vel = plausible_velocity(line_velocity(line, cfg), track, slot, cfg)
    col = float(cols[k])
    if cfg.column_at_slot_end:
        col += vel * (cfg.slot_us - float(line["t_mean"])) / cfg.slot_us
    if abs(col + sign * half - pred) > col_gate:
        return None  # one line's drift must not carry the target away
    return (float(line["theta"]), float(track.width[0]), col + sign * half, vel,
            float(line["support"]))


def _report_single(one, track: Track, slot: int, cfg: PoleConfig):
    th, w, col, vel, _ = one
    _, _, cov = track.predict(slot, cfg)
    # the width is held, not extrapolated: nothing measures it now
    kept = Track(slot, col, vel, np.array([w, 0.0]), cov, single=track.single + 1,
                 hits=track.hits, strength=track.strength, theta=th,
                 span=swept(track, slot, col), identity_width=track.identity_width)
    return (th, w, col, 1), kept


# --------------------------------------------------------------------------------------
# The decision
# --------------------------------------------------------------------------------------


def decide(lines_p: np.ndarray, lines_m: np.ndarray, cand: np.ndarray, cfg: PoleConfig,
           track: Track | None, slot: int, events=None):
    """One slot's pole and the track after it, from its lines and candidate pairs.

    Parameters
    ----------
    lines_p, lines_m : (K,) structured ndarray of :data:`eventkit.perception.lines.LINE_DTYPE`
        The slot's ON and OFF lines.
    cand : (M, 9) ndarray
        :func:`eventkit.perception.pole.robust.pair_candidates` of them.
    track : Track or None
        The track before the slot.
    events : tuple (x, y, t, on), optional
        The slot's events as :func:`eventkit.perception.pole.robust.event_columns` gives them.

    Returns
    -------
    pole : tuple (theta, width, offset, edges) or None
    track : Track or None
    """
    track = alive(track, slot, cfg)
    if track is None:
        if cand.shape[0] == 0:
            return None, None
        k = acquire(cand, lines_p, lines_m, events, cfg)
        return report_pair(refined(cand[k], events, cfg), None, slot, cfg)
    locked = is_locked(track, cfg)
    best = strongest(cand) if cand.shape[0] else None
    if best is not None:
        ok = consistent(cand, track, slot, cfg)
        if not locked and cfg.confirm_by_acquisition:
            # a tentative track is confirmed only by pairs the first lock picks again
            k = acquire(cand, lines_p, lines_m, events, cfg)
            return report_pair(refined(cand[k], events, cfg), track if ok[k] else None,
                               slot, cfg)
        if ok.any():
            k = strongest(cand, np.flatnonzero(ok))
            if locked or cand[k, C_STR] >= cfg.track_preference * cand[best, C_STR]:
                return report_pair(refined(cand[k], events, cfg), track, slot, cfg)
    may_single = (cfg.single_edge and track.single < cfg.track_timeout_slots
                  and track.hits >= SINGLE_EDGE_MIN_HITS)
    lines = np.concatenate([lines_p, lines_m])
    if may_single:
        one = single_edge(lines, track, slot, cfg)
        # a tentative track's edge must beat every pair: a seen pair is better evidence
        if one is not None and (locked or best is None or one[4] >= cand[best, C_STR]):
            return _report_single(one, track, slot, cfg)
    if locked:
        if best is not None:
            ok = same_object(cand, track, slot, cfg)
            if ok.any():
                k = strongest(cand, np.flatnonzero(ok))
                return report_pair(refined(cand[k], events, cfg), track, slot, cfg)
        if may_single and cfg.weak_edge:
            one = single_edge(lines, track, slot, cfg, weak=True)
            if one is not None:
                return _report_single(one, track, slot, cfg)
        return coasted(track, slot, cfg), track
    if best is None or cand[best, C_STR] < cfg.replace_ratio * track.strength:
        # a weak pair elsewhere does not end a strong track at once
        return coasted(track, slot, cfg), track
    k = acquire(cand, lines_p, lines_m, events, cfg)
    return report_pair(refined(cand[k], events, cfg), None, slot, cfg)


# --------------------------------------------------------------------------------------
# The slot: lines by the reference or by the kernels, then the decision
# --------------------------------------------------------------------------------------


def slot_lines(theta, rho, t, weight, cfg: PoleConfig) -> np.ndarray:
    """One polarity's lines (:func:`eventkit.perception.lines.extract_lines`, followed and
    merged)."""
    kw = dict(cluster_dtheta_deg=cfg.cluster_dtheta_deg, cluster_drho_px=cfg.cluster_drho_px)
    lines = extract_lines(theta, rho, t, weight, min_support=cfg.min_support,
                          max_lines=cfg.max_lines, **kw)
    if cfg.merge_moving:
        lines = merge_moving(follow_motion(lines, theta, rho, t, weight, **kw))
    return lines


def robust_pole_reference(theta, rho, t, polarity, cfg: PoleConfig, track: Track | None,
                          slot: int, weight=None, events=None, *, lines_out=None):
    """The robust method's pole for one slot and the track after it (the reference: lines
    and candidates by NumPy).

    Parameters
    ----------
    theta, rho, t, polarity : (N,) ndarray
        The slot's spikes; ``t`` in µs relative to the slot's start.
    weight : (N,) ndarray, optional
        Per-spike weights (see :func:`eventkit.perception.lines.extract_lines`).
    events : tuple (x, y, t, on) of (M,) ndarrays, optional
        The slot's events (``t`` µs from the slot's start), to refine the chosen pair
        (:func:`eventkit.perception.pole.refine.refine_pair`) and to measure edges' extents.
    lines_out : list, optional
        Receives the slot's ``(ON lines, OFF lines)`` (:data:`LINE_DTYPE`), for ``/lines``.

    Returns
    -------
    pole : tuple (theta, width, offset, edges) or None
    track : Track or None
    """
    pos = polarity > 0
    wt = np.ones(theta.size) if weight is None else weight
    lines_p = slot_lines(theta[pos], rho[pos], t[pos], wt[pos], cfg)
    lines_m = slot_lines(theta[~pos], rho[~pos], t[~pos], wt[~pos], cfg)
    if lines_out is not None:
        lines_out.append((lines_p.copy(), lines_m.copy()))
    cand = pair_candidates(lines_p, lines_m, cfg)
    return decide(lines_p, lines_m, cand, cfg, track, slot, events)


_NO_WEIGHT = np.empty(0)


def _exact(weight: np.ndarray) -> bool:
    """Whether :func:`eventkit.perception.lines.extract_lines` runs its kernel on these weights."""
    return bool(np.all(weight == np.round(weight)) and np.all(np.abs(weight) < 2**40))


def _as_lines(arr: np.ndarray) -> np.ndarray:
    """A kernel's (K, 6) lines as :data:`~eventkit.perception.lines.LINE_DTYPE` rows."""
    return np.ascontiguousarray(arr).view(LINE_DTYPE).reshape(-1)


def robust_pole(theta, rho, t, polarity, cfg: PoleConfig, track: Track | None,
                slot: int, weight=None, events=None, *, t0: int = 0, events_t0: int = 0,
                lines_out=None):
    """:func:`robust_pole_reference` with the lines and candidates of
    :mod:`eventkit.perception.pole._robust_kernel`:
    the same pole and track, bit for bit.

    Parameters as :func:`robust_pole_reference`, but ``t`` may be absolute: ``t - t0`` is the time
    from the slot's start (likewise the events' ``t - events_t0``), and the arrays may have
    any integer (spikes) or numeric (events) dtype. Weights that are not all integers, and
    machines whose NumPy computes sin or cos unlike the kernels, get the reference.
    """
    if events is not None:
        events = event_columns(events, events_t0)
    if (weight is not None and not _exact(weight)) or not kernels_match_numpy():
        return robust_pole_reference(np.asarray(theta, np.int64), np.asarray(rho, np.int64),
                                     np.asarray(t) - t0, polarity, cfg, track, slot, weight,
                                     events, lines_out=lines_out)
    lp, lm, cand = K.slot_candidates_kernel(theta, rho, t, polarity,
                                            _NO_WEIGHT if weight is None else weight, t0,
                                            kernel_params(cfg))
    lp, lm = _as_lines(lp), _as_lines(lm)
    if lines_out is not None:
        lines_out.append((lp.copy(), lm.copy()))
    return decide(lp, lm, cand, cfg, track, slot, events)
