"""Figure 7 of the paper (``fig7_width_distance.png``): the pole's width and distance over time.

The upper graph is the pole's width in px, the lower one the distance to the pole: the
detections and both depth estimators (the paper's Eq. 4 and the robust one) against the
ground truth (:func:`read_width_distance`), with their errors (:func:`compare_with_truth`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from eventkit.io.replayfile import first_group, read_dataset
from eventkit.io.schema import DEPTH, GROUND_TRUTH, POLE, h5path, online, rooted
from pipelines.fig_common import Missing, empty, new_figure


def compare_with_truth(t_us, values, truth_t_us, truth) -> dict[str, float]:
    """Errors of estimates against a ground-truth series interpolated at their times.

    Parameters
    ----------
    t_us : (N,) int ndarray
        Times of the estimates, µs.
    values : (N,) float ndarray
        Estimates (NaN where none was made).
    truth_t_us, truth : (M,) ndarrays
        Ground truth, µs and the unit of ``values``; estimates outside its time span are not
        compared.

    Returns
    -------
    dict
        ``n`` (estimates), ``n_finite`` (finite and inside the truth's span),
        ``median_abs_error``, ``median_rel_error`` (|error| / truth; NaN when none compared).

    Examples
    --------
    >>> e = compare_with_truth([0, 10, 20], [1.0, np.nan, 4.0], [0, 20], [2.0, 2.0])
    >>> e["n"], e["n_finite"], e["median_abs_error"], e["median_rel_error"]
    (3, 2, 1.5, 0.75)
    """
    t = np.asarray(t_us, np.float64)
    v = np.asarray(values, np.float64)
    tt = np.asarray(truth_t_us, np.float64)
    tv = np.asarray(truth, np.float64)
    out = {"n": int(v.size), "n_finite": 0, "median_abs_error": math.nan,
           "median_rel_error": math.nan}
    if v.size == 0 or tt.size == 0:
        return out
    ref = np.interp(t, tt, tv)
    ok = np.isfinite(v) & np.isfinite(ref) & (t >= tt[0]) & (t <= tt[-1])
    out["n_finite"] = int(ok.sum())
    if ok.any():
        err = np.abs(v[ok] - ref[ok])
        out["median_abs_error"] = float(np.median(err))
        with np.errstate(divide="ignore", invalid="ignore"):
            out["median_rel_error"] = float(np.median(err / np.abs(ref[ok])))
    return out


@dataclass(frozen=True, kw_only=True, eq=False)
class WidthDistance:
    """Pole widths and distances for Figure 7 (any series may be empty)."""

    det_t_us: np.ndarray
    """(N,) int64: pole detections' times (end of the time slot), µs."""
    det_width_px: np.ndarray
    """(N,) float32: detected width, px."""
    det_source: str
    """Dataset of the detections."""
    depth_t_us: np.ndarray
    """(M,) int64: depth estimates' times, µs."""
    depth_paper_m: np.ndarray
    """(M,) float64: the paper's estimator (Eq. 4), m, NaN where undefined."""
    depth_robust_m: np.ndarray
    """(M,) float64: the robust estimator, m, NaN where undefined."""
    depth_source: str
    """Group of the depth estimates."""
    gt_t_us: np.ndarray
    """(K,) int64: ground-truth times, µs."""
    gt_width_px: np.ndarray
    """(K,) float32: projected width at row 64, px."""
    gt_depth_m: np.ndarray
    """(K,) float64: the pole axis' depth along the optical axis, m (Eq. 3's d)."""


def read_width_distance(rec_h5, replay_h5=None) -> WidthDistance:
    """Pole widths, depth estimates and their ground truth.

    Detections and depths come from the replay (``/pole``, ``/depth``) when given and present,
    else from the recording's ``/online/pole``, ``/online/depth``.

    Raises
    ------
    Missing
        No detections and no ground-truth widths.
    """
    det, det_source = first_group([(replay_h5, POLE), (rec_h5, online(POLE))], ("t", "width"))
    depth, depth_source = first_group([(replay_h5, DEPTH), (rec_h5, online(DEPTH))],
                                       ("t", "distance"))
    gt, _ = first_group([(rec_h5, GROUND_TRUTH)], ("t", "pole_width_px"))
    if not len(det.get("t", ())) and not len(gt.get("t", ())):
        raise Missing("no pole widths: no detections in /pole/width of a replay or in "
                       "/online/pole/width, and no /ground_truth/pole_width_px (replay the "
                       "recording with --stage pole or later and pass the replay)")
    if depth:
        robust = read_dataset(replay_h5 if depth_source == rooted(DEPTH) else rec_h5,
                              h5path(depth_source[1:], "distance_robust"))
        n = len(depth["t"])
        depth["distance_robust"] = (robust[:n] if robust is not None and len(robust) >= n
                                    else np.full(n, np.nan))
    gt_t = gt.get("t", empty(np.int64))
    gt_d = read_dataset(rec_h5, h5path(GROUND_TRUTH, "pole_depth"))
    if gt_d is None or len(gt_d) < len(gt_t):
        gt_d = np.full(len(gt_t), np.nan)
    return WidthDistance(
        det_t_us=det.get("t", empty(np.int64)).astype(np.int64),
        det_width_px=det.get("width", empty(np.float32)),
        det_source=h5path(det_source, "width") if det else "",
        depth_t_us=depth.get("t", empty(np.int64)).astype(np.int64),
        depth_paper_m=depth.get("distance", empty(np.float64)).astype(np.float64),
        depth_robust_m=depth.get("distance_robust", empty(np.float64)).astype(np.float64),
        depth_source=depth_source, gt_t_us=gt_t.astype(np.int64),
        gt_width_px=gt.get("pole_width_px", empty(np.float32)),
        gt_depth_m=gt_d[:len(gt_t)].astype(np.float64))


def _error_label(name: str, stats: dict[str, float], unit: str) -> str:
    if not stats["n_finite"]:
        return f"{name} ({stats['n']})"
    if unit == "%":
        return (f"{name} ({stats['n_finite']}/{stats['n']}, median error "
                f"{stats['median_rel_error'] * 100:.0f} %)")
    return (f"{name} ({stats['n_finite']}/{stats['n']}, median |error| "
            f"{stats['median_abs_error']:.2f} {unit})")


def plot_width_distance(data: WidthDistance) -> Figure:
    """Figure 7: the pole's width (upper graph) and the distance to it (lower graph)."""
    has_depth = data.depth_t_us.size > 0 or np.isfinite(data.gt_depth_m).any()
    fig = new_figure(11.5, 7.0 if has_depth else 3.8)
    axes = fig.subplots(2 if has_depth else 1, 1, sharex=True, squeeze=False)[:, 0]
    ax = axes[0]
    if data.gt_t_us.size:
        ax.plot(data.gt_t_us * 1e-6, data.gt_width_px, color="k", lw=1.2,
                label="ground truth (projected width at row 64)")
    if data.det_t_us.size:
        stats = compare_with_truth(data.det_t_us, data.det_width_px, data.gt_t_us,
                                   data.gt_width_px)
        name = f"detected, {data.det_source}"
        ax.plot(data.det_t_us * 1e-6, data.det_width_px, ".", ms=3.5, color="tab:blue",
                label=_error_label(name, stats, "px") if data.gt_t_us.size else name)
    else:
        ax.text(0.02, 0.9, "no pole detections", transform=ax.transAxes, color="tab:red")
    ax.set(ylabel="pole width (px)", title="Width of the target pole in the DVS image")
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    if has_depth:
        ax = axes[1]
        finite_gt = data.gt_depth_m[np.isfinite(data.gt_depth_m)]
        if finite_gt.size:
            ax.plot(data.gt_t_us * 1e-6, data.gt_depth_m, color="k", lw=1.2,
                    label="ground truth (depth of the pole's axis)")
            ymax = 1.4 * float(finite_gt.max())
        else:
            est = np.concatenate([data.depth_paper_m, data.depth_robust_m])
            est = est[np.isfinite(est)]
            ymax = 1.2 * float(np.percentile(est, 95)) if est.size else 1.0
        hidden = []
        for values, name, style in (
                (data.depth_paper_m, "Eq. 4 (paper)", {"color": "tab:orange", "ms": 3.5}),
                (data.depth_robust_m, "robust (bearing-corrected width fit)", {"color": "tab:green",
                                                                "ms": 3.5})):
            stats = compare_with_truth(data.depth_t_us, values, data.gt_t_us, data.gt_depth_m)
            label = _error_label(name, stats, "%") if finite_gt.size else name
            ax.plot(data.depth_t_us * 1e-6, values, ".", label=label, **style)
            out = int(np.sum(np.isfinite(values) & ((values > ymax) | (values < 0))))
            if out:
                hidden.append(f"{out} {name} estimates")
        if finite_gt.size:
            ax.text(1.01, 0.45, _bin_note(data), transform=ax.transAxes, fontsize=7,
                    color="0.3", ha="left", va="bottom")
        if hidden:
            note = "\n".join([f"not shown, outside 0–{ymax:.1f} m:", *hidden])
            ax.text(1.01, 0.0, note, transform=ax.transAxes, ha="left", va="bottom",
                    fontsize=7, color="0.3")
        ax.set(ylabel="distance (m)", ylim=(0, ymax),
               title=f"Distance to the target pole ({data.depth_source or 'no estimates'})")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return fig


def _bin_note(data: WidthDistance) -> str:
    """The robust estimator's median relative error per 0.5 m bin of the true depth."""
    from pipelines.metrics import DEPTH_BINS_M, depth_errors

    parts = []
    for lo, hi in DEPTH_BINS_M:
        r = depth_errors(data.depth_t_us, data.depth_robust_m, data.gt_t_us, data.gt_depth_m,
                         depth_range_m=(lo, hi))
        e = r["rel_err_median"]
        parts.append(f"  {lo:g}–{hi:g} m: " + ("n/a" if e != e else f"{100 * e:.0f} %"))
    return "\n".join(["robust, median relative error", "per true-depth bin:", *parts])


def figure(rec_h5, replay_h5=None) -> tuple[Figure, dict]:
    """Figure 7 and the data it was drawn from."""
    data = read_width_distance(rec_h5, replay_h5)
    return plot_width_distance(data), {
        "widths": data.det_source, "depth": data.depth_source,
        "ground_truth": ", ".join(rooted(h5path(GROUND_TRUTH, name))
                                  for name in ("pole_width_px", "pole_depth"))
        if data.gt_t_us.size else ""}
