"""Pole detection scored against ground truth: only right answers count.

A slot's reported pole is *good* when it is where the truth is: its centre column within
:data:`GOOD_COLUMN_PX` and its width within ``max(GOOD_WIDTH_PX, GOOD_WIDTH_FRAC · truth)`` of
the ground truth at the slot's end. :func:`pole_good` gives the share of good slots among
those whose two pole edges both lie inside the sensor (``pole_good_rate``), overall and per
true width (far, mid, near). :func:`pole_detection` keeps the any-detection rate (a pole of
any width anywhere counts), which cannot tell a good detector from a useless one; it stays
for comparison under a name that says so.

Notes
-----
Times are integer µs; slot ``k`` is ``[k·slot, (k+1)·slot)`` and a pole belongs to the slot
whose end its ``t`` is (any ``t`` in ``(k·slot, (k+1)·slot]``). Columns are px from the left
edge, pixel centres at integers: the sensor spans columns ``0 … width − 1``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from eventkit.errors import EventkitError

MIN_WIDTH_IN_VIEW_PX = 1.0
"""A pole is in view only if its projected width at the reference row is at least this, px."""

GOOD_COLUMN_PX = 2.0
"""A good pole's centre column is within this of the truth, px."""
GOOD_WIDTH_PX = 1.0
"""A good pole's width is within ``max(GOOD_WIDTH_PX, GOOD_WIDTH_FRAC · truth)``, px."""
GOOD_WIDTH_FRAC = 0.10
"""Relative part of the width tolerance (10 % of the true width)."""

WIDTH_BINS = (("far", 0.0, 8.0), ("mid", 8.0, 20.0), ("near", 20.0, math.inf))
"""True-width bins ``(name, lo, hi]`` px: a 0.1 m pole is 4 px at 2.5 m, 8 px at 1.25 m,
20 px at 0.5 m."""

NAN = math.nan


def truth_at(t_truth, values, t) -> np.ndarray:
    """Ground truth ``values`` (sampled at ``t_truth`` µs) linearly interpolated at ``t``.

    Outside ``[t_truth[0], t_truth[-1]]`` the result is NaN (no extrapolation), and so is any
    point next to a NaN sample.

    Examples
    --------
    >>> truth_at([0, 10, 20], [1.0, 2.0, 4.0], [5, 15, 20, 25]).tolist()
    [1.5, 3.0, 4.0, nan]
    """
    tt = np.asarray(t_truth, np.float64)
    v = np.asarray(values, np.float64)
    q = np.atleast_1d(np.asarray(t, np.float64))
    if tt.size == 0:
        return np.full(q.shape, NAN)
    out = np.interp(q, tt, v)
    out[(q < tt[0]) | (q > tt[-1])] = NAN
    return out


def in_view(width_px, offset_px, sensor_width: int,
            min_width_px: float = MIN_WIDTH_IN_VIEW_PX) -> np.ndarray:
    """Whether the pole is in view: centre column ``0 <= offset < sensor_width`` and projected
    width ``>= min_width_px`` (NaN is never in view).

    Examples
    --------
    >>> in_view([4.0, 4.0, 0.5, 4.0, np.nan], [64.0, 128.0, 64.0, -0.1, 64.0], 128).tolist()
    [True, False, False, False, False]
    """
    w = np.asarray(width_px, np.float64)
    c = np.asarray(offset_px, np.float64)
    with np.errstate(invalid="ignore"):
        return (w >= min_width_px) & (c >= 0) & (c < sensor_width)


def both_edges_in_view(width_px, offset_px, sensor_width: int,
                       min_width_px: float = MIN_WIDTH_IN_VIEW_PX) -> np.ndarray:
    """Whether both silhouette edges, ``offset ∓ width/2``, lie within columns
    ``0 … sensor_width − 1`` (and the width is at least ``min_width_px``).

    Examples
    --------
    >>> both_edges_in_view([10.0, 10.0, 10.0], [5.0, 4.9, 122.0], 128).tolist()
    [True, False, True]
    """
    w = np.asarray(width_px, np.float64)
    c = np.asarray(offset_px, np.float64)
    with np.errstate(invalid="ignore"):
        return (w >= min_width_px) & (c - w / 2 >= 0) & (c + w / 2 <= sensor_width - 1)


def _slots(slot_us: int, t_truth, t_end_us: int | None) -> tuple[int, np.ndarray]:
    slot_us = int(slot_us)
    if slot_us <= 0:
        raise EventkitError(f"metrics: slot must be positive, got {slot_us} us")
    tt = np.asarray(t_truth, np.int64)
    if t_end_us is None:
        t_end_us = int(tt[-1]) if tt.size else 0
    n_slots = int(t_end_us // slot_us)
    return n_slots, (np.arange(n_slots, dtype=np.int64) + 1) * slot_us


def _slot_of(pole_t, slot_us: int) -> np.ndarray:
    pt = np.asarray(pole_t, np.int64)
    return -(-pt // int(slot_us)) - 1  # ceil(t / slot) - 1


def pole_detection(pole_t, slot_us: int, t_truth, width_truth, offset_truth, *,
                   sensor_width: int, t_end_us: int | None = None,
                   min_width_px: float = MIN_WIDTH_IN_VIEW_PX) -> dict[str, Any]:
    """Any-detection rate over the slots whose end sees the pole in view.

    A slot counts as detected if it holds any pole, wherever and however wide: the rate
    says how often the detector answers, not whether the answer is right (see
    :func:`pole_good`). The slots counted are those ending within the ground truth,
    ``(k+1)·slot <= t_end_us`` (default: the last ground-truth time).

    Returns
    -------
    dict
        ``slots``, ``slots_in_view``, ``detected_in_view``, ``any_detection_rate`` (the
        ratio; NaN without slots in view), ``detections``, ``detections_out_of_view`` (poles
        in slots whose end does not see the pole: false positives).

    Examples
    --------
    >>> r = pole_detection([50, 150], 50, [0, 200], [5.0, 5.0], [60.0, 70.0],
    ...                    sensor_width=128)
    >>> r["slots_in_view"], r["detected_in_view"], r["any_detection_rate"]
    (4, 2, 0.5)
    """
    n_slots, ends = _slots(slot_us, t_truth, t_end_us)
    view = in_view(truth_at(t_truth, width_truth, ends), truth_at(t_truth, offset_truth, ends),
                   sensor_width, min_width_px)
    k = _slot_of(pole_t, slot_us)
    k = np.unique(k[(k >= 0) & (k < n_slots)])
    detected = np.zeros(n_slots, bool)
    detected[k] = True
    n_view = int(view.sum())
    hit = int((detected & view).sum())
    return {"slots": n_slots, "slots_in_view": n_view, "detected_in_view": hit,
            "any_detection_rate": hit / n_view if n_view else NAN,
            "detections": int(np.size(pole_t)),
            "detections_out_of_view": int((detected & ~view).sum())}


def _stats(err: np.ndarray, prefix: str, unit: str) -> dict[str, float]:
    a = np.abs(err)
    if err.size == 0:
        return {f"{prefix}_abs_err_median_{unit}": NAN, f"{prefix}_abs_err_p90_{unit}": NAN,
                f"{prefix}_bias_{unit}": NAN}
    return {f"{prefix}_abs_err_median_{unit}": float(np.median(a)),
            f"{prefix}_abs_err_p90_{unit}": float(np.percentile(a, 90)),
            f"{prefix}_bias_{unit}": float(np.median(err))}


def pole_errors(pole_t, width, offset, t_truth, width_truth, offset_truth, *,
                sensor_width: int, min_width_px: float = MIN_WIDTH_IN_VIEW_PX
                ) -> dict[str, Any]:
    """Width and column errors of detected poles against the ground truth at each pole's t.

    Only poles whose interpolated truth is in view (:func:`in_view`) and whose own value is
    finite count. Errors are ``detected − truth``, px.

    Returns
    -------
    dict
        ``pole_errors_n`` and, for ``width`` and ``col``: ``pole_<x>_abs_err_median_px``,
        ``pole_<x>_abs_err_p90_px`` (90th percentile, linear interpolation) and
        ``pole_<x>_bias_px`` (median signed error).

    Examples
    --------
    >>> r = pole_errors([10, 20, 30], [6.0, 4.0, 9.0], [64.0, 60.0, 70.0],
    ...                 [0, 40], [5.0, 5.0], [64.0, 64.0], sensor_width=128)
    >>> r["pole_errors_n"], r["pole_width_abs_err_median_px"], r["pole_col_bias_px"]
    (3, 1.0, 0.0)
    """
    pt = np.asarray(pole_t, np.int64)
    w = np.asarray(width, np.float64)
    c = np.asarray(offset, np.float64)
    wt = truth_at(t_truth, width_truth, pt)
    ct = truth_at(t_truth, offset_truth, pt)
    ok = in_view(wt, ct, sensor_width, min_width_px) & np.isfinite(w) & np.isfinite(c)
    return {"pole_errors_n": int(ok.sum()), **_stats(w[ok] - wt[ok], "pole_width", "px"),
            **_stats(c[ok] - ct[ok], "pole_col", "px")}


def is_good(width, offset, width_truth, offset_truth) -> np.ndarray:
    """Whether reported poles are where the truth is (see the module's tolerances).

    Examples
    --------
    >>> is_good([5.0, 5.0, 33.0, 40.0], [64.0, 66.5, 64.0, 64.0],
    ...         [4.2, 4.2, 30.0, 30.0], [64.0, 64.0, 62.0, 64.0]).tolist()
    [True, False, True, False]
    """
    w, c = np.asarray(width, np.float64), np.asarray(offset, np.float64)
    wt, ct = np.asarray(width_truth, np.float64), np.asarray(offset_truth, np.float64)
    tol = np.maximum(GOOD_WIDTH_PX, GOOD_WIDTH_FRAC * wt)
    with np.errstate(invalid="ignore"):
        return (np.abs(c - ct) <= GOOD_COLUMN_PX) & (np.abs(w - wt) <= tol)


def pole_good(pole_t, width, offset, slot_us: int, t_truth, width_truth, offset_truth, *,
              sensor_width: int, t_end_us: int | None = None) -> dict[str, Any]:
    """The share of slots with both pole edges in view whose reported pole is good.

    The truth is taken at each slot's end (the pole's ``t``). A slot with both edges in view
    and no pole counts as not good. Per true-width bin (:data:`WIDTH_BINS`) the same share,
    and the width and column errors of the slots that hold a pole.

    Returns
    -------
    dict
        ``both_edges_slots``, ``good_slots``, ``good_rate`` (NaN without such slots) and,
        for each bin ``b`` in far, mid, near: ``good_<b>_slots`` (the bin's slots),
        ``good_<b>_rate``, and ``<b>_width_abs_err_median_px``, ``<b>_width_abs_err_p90_px``,
        ``<b>_col_abs_err_median_px``, ``<b>_col_abs_err_p90_px``.

    Examples
    --------
    >>> # two slots, truth 5 px wide at column 60: one pole right, one 3 px too narrow
    >>> r = pole_good([50, 100], [5.2, 2.0], [60.5, 60.0], 50, [0, 100], [5.0, 5.0],
    ...               [60.0, 60.0], sensor_width=128)
    >>> r["both_edges_slots"], r["good_slots"], r["good_rate"], r["good_far_rate"]
    (2, 1, 0.5, 0.5)
    """
    n_slots, ends = _slots(slot_us, t_truth, t_end_us)
    wt = truth_at(t_truth, width_truth, ends)
    ct = truth_at(t_truth, offset_truth, ends)
    both = both_edges_in_view(wt, ct, sensor_width)
    w = np.full(n_slots, NAN)
    c = np.full(n_slots, NAN)
    k = _slot_of(pole_t, slot_us)
    keep = (k >= 0) & (k < n_slots)
    # at most one pole per slot; should a file hold more, the last one stands
    w[k[keep]] = np.asarray(width, np.float64)[keep]
    c[k[keep]] = np.asarray(offset, np.float64)[keep]
    good = both & is_good(w, c, wt, ct)
    n_both = int(both.sum())
    out: dict[str, Any] = {"both_edges_slots": n_both, "good_slots": int(good.sum()),
                           "good_rate": float(good.sum() / n_both) if n_both else NAN}
    for name, lo, hi in WIDTH_BINS:
        with np.errstate(invalid="ignore"):
            sel = both & (wt > lo) & (wt <= hi)
        n = int(sel.sum())
        out[f"good_{name}_slots"] = n
        out[f"good_{name}_rate"] = float(good[sel].sum() / n) if n else NAN
        has = sel & np.isfinite(w) & np.isfinite(c)
        for what, err in (("width", w - wt), ("col", c - ct)):
            s = _stats(err[has], f"{name}_{what}", "px")
            out.update({k_: v for k_, v in s.items() if "bias" not in k_})
    return out
