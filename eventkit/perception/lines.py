"""Line clusters from Hough line spikes: greedy non-maximum suppression in (θ, ρ).

The spiking Hough network fires several spikes per image line and slot, spread over a few
cells of (θ, ρ) by its ±3 inhibition window and by the line's motion. :func:`extract_lines`
groups one polarity's spikes into lines with sub-pixel means and the statistics of their
drift over the slot; the robust pole method (:mod:`eventkit.perception.pole.robust`) pairs them.
:func:`cluster_lines_reference` is the plain NumPy reference of the numba kernel that does the work.
"""

from __future__ import annotations

import numpy as np

from eventkit.perception._lines_kernel import cluster_kernel, follow_kernel, stats_kernel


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


LINE_ROW_DTYPE = np.dtype([("t", "<i8"), ("theta", "<f4"), ("rho", "<f4"), ("polarity", "i1"),
                           ("support", "<f4"), ("column", "<f4"), ("velocity_px_s", "<f4"),
                           ("rank", "u1"), ("pole", "u1")])
"""dtype of a row of ``/lines`` (``--stage lines``): one line the pole detector worked from,
per slot. ``t`` µs (the slot's end, as the pole's row), ``theta`` deg (0–180, 90 =
vertical) and ``rho`` px, the means of its spikes (:data:`LINE_DTYPE`), ``polarity`` ±1,
``support`` its spikes (or summed votes), ``column`` where it crosses the reference row, px,
``velocity_px_s`` the drift of its ``rho`` over the slot (px/s, 0 when its spikes share one
time), ``rank`` 0 for the strongest line of its polarity in the slot, 1 the next, ...,
``pole`` 1 for the lines at the slot's pole edges (within 1.5 px of them), else 0."""

POLE_EDGE_TOLERANCE_PX = 1.5
"""A line is one of the pole's edges when it crosses the reference row this close to one."""


def line_rows(lines_on: np.ndarray, lines_off: np.ndarray, t_end: int, row: float,
              pole=None) -> np.ndarray:
    """One slot's lines of both polarities as :data:`LINE_ROW_DTYPE` rows, strongest first.

    ``pole`` is the slot's ``(theta, width, offset, ...)`` or None; the lines within
    :data:`POLE_EDGE_TOLERANCE_PX` of its edges at ``row`` are marked.

    Examples
    --------
    >>> on = np.zeros(2, LINE_DTYPE); on["theta"], on["rho"], on["support"] = 90, [40, 70], [9, 30]
    >>> off = np.zeros(1, LINE_DTYPE); off["theta"], off["rho"], off["support"] = 90, 50, 20
    >>> rows = line_rows(on, off, 50_000, 64.0, pole=(90.0, 10.0, 45.0))
    >>> rows[["rho", "polarity", "rank", "pole"]].tolist()
    [(70.0, 1, 0, 0), (40.0, 1, 1, 1), (50.0, -1, 0, 1)]
    """
    parts = []
    for lines, sign in ((lines_on, 1), (lines_off, -1)):
        lines = lines[np.argsort(-lines["support"], kind="stable")]
        rows = np.zeros(len(lines), LINE_ROW_DTYPE)
        rows["t"], rows["polarity"] = t_end, sign
        for name in ("theta", "rho", "support"):
            rows[name] = lines[name]
        rows["column"] = line_column(lines["theta"], lines["rho"], row)
        moving = lines["s_tt"] > 0
        rows["velocity_px_s"][moving] = lines["s_tr"][moving] / lines["s_tt"][moving] * 1e6
        rows["rank"] = np.minimum(np.arange(len(lines)), 255)
        if pole is not None:
            edges = np.array([pole[2] - pole[1] / 2, pole[2] + pole[1] / 2])
            near = np.abs(rows["column"][:, None].astype(np.float64) - edges[None, :])
            rows["pole"] = np.any(near <= POLE_EDGE_TOLERANCE_PX, axis=1)
        parts.append(rows)
    return np.concatenate(parts)


def cluster_lines_reference(theta, rho, wt, rt, rr, min_support, max_lines) -> np.ndarray:
    """Greedy non-maximum suppression in (θ, ρ): each spike's line number, or −1.

    The plain NumPy reference of :func:`cluster_kernel` (same arguments, same result).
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
        (:mod:`eventkit.perception.framehough`). Supports and means are weighted.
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
    labels = cluster_kernel(*args) if (exact and theta.size) else cluster_lines_reference(*args)
    n_lines = int(labels.max()) + 1 if labels.size else 0
    out = np.empty(n_lines, LINE_DTYPE)
    if n_lines == 0:
        return out
    stats = stats_kernel(labels, n_lines, theta, rho, tt, wt)
    for name, column in zip(("support", "theta", "rho", "t_mean", "s_tt", "s_tr"), stats,
                            strict=True):
        out[name] = column
    return out


def line_stats_reference(labels, n_lines, theta, rho, t, wt):
    """The NumPy reference of :func:`stats_kernel` (same arguments, same sums)."""
    out = np.empty(n_lines, LINE_DTYPE)
    m = labels >= 0
    lab, w = labels[m], wt[m]
    r, tm = rho[m].astype(np.float64), t[m]
    sw = np.bincount(lab, w, n_lines)
    out["support"] = sw
    out["theta"] = np.bincount(lab, w * theta[m], n_lines) / sw
    out["rho"] = rm = np.bincount(lab, w * r, n_lines) / sw
    out["t_mean"] = tmm = np.bincount(lab, w * tm, n_lines) / sw
    dt = tm - tmm[lab]
    out["s_tt"] = np.bincount(lab, w * dt * dt, n_lines)
    out["s_tr"] = np.bincount(lab, w * dt * (r - rm[lab]), n_lines)
    return out


def _pooled(a, b) -> tuple:
    """The statistics of the union of two lines' spikes (weighted; parallel-axis sums)."""
    n = a["support"] + b["support"]
    t = (a["support"] * a["t_mean"] + b["support"] * b["t_mean"]) / n
    r = (a["support"] * a["rho"] + b["support"] * b["rho"]) / n
    th = (a["support"] * a["theta"] + b["support"] * b["theta"]) / n
    da, db = a["t_mean"] - t, b["t_mean"] - t
    s_tt = a["s_tt"] + b["s_tt"] + a["support"] * da * da + b["support"] * db * db
    s_tr = (a["s_tr"] + b["s_tr"] + a["support"] * da * (a["rho"] - r)
            + b["support"] * db * (b["rho"] - r))
    return th, r, n, t, s_tt, s_tr


def merge_moving(lines: np.ndarray, *, max_dtheta_deg: float = 3.0, max_gap_px: float = 2.0,
                 min_speed_px_per_us: float = 50e-6) -> np.ndarray:
    """Join the pieces of a fast line that the (θ, ρ) window cut apart.

    A line moving ``v`` px per µs traces ``ρ = ρ₀ + v·t`` over the slot; once it moves more
    than the cluster window, :func:`extract_lines` returns it as several lines, each holding
    the spikes of part of the slot. Two lines of one polarity are joined when their angles
    differ by at most ``max_dtheta_deg``, both move the same way faster than
    ``min_speed_px_per_us``, and each one's drift carries it to the other's mean (time, ρ)
    within ``max_gap_px``. Joining repeats until no pair qualifies.

    Examples
    --------
    >>> # two pieces of a line at 1 px/ms: rho 40 at 10 ms and 50 at 20 ms
    >>> lines = np.array([(90.0, 40.0, 10.0, 10_000.0, 8.25e7, 8.25e4),
    ...                   (90.0, 50.0, 10.0, 20_000.0, 8.25e7, 8.25e4)], LINE_DTYPE)
    >>> m = merge_moving(lines)
    >>> m.size, float(m["rho"][0]), float(m["s_tr"][0] / m["s_tt"][0]) * 1e3
    (1, 45.0, 1.0)
    """
    arr = lines
    if np.count_nonzero(np.abs(_drift(arr)) >= min_speed_px_per_us) >= 2:
        while (pair := _joinable(arr, max_dtheta_deg, max_gap_px,
                                 min_speed_px_per_us)) is not None:
            i, j = pair
            out = arr.tolist()
            out[i] = _pooled(arr[i], arr[j])
            del out[j]
            arr = np.array(out, LINE_DTYPE)
    return arr[np.argsort(-arr["support"], kind="stable")]


def _drift(lines: np.ndarray) -> np.ndarray:
    """Each line's drift of ρ, px per µs (0 where its spikes share one time)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(lines["s_tt"] > 0, lines["s_tr"] / lines["s_tt"], 0.0)


def _joinable(arr: np.ndarray, max_dtheta_deg, max_gap_px, min_speed_px_per_us):
    """The first pair ``(i, j)``, ``i < j``, that :func:`merge_moving` joins, or None."""
    v = _drift(arr)
    for i in range(arr.size):
        for j in range(i + 1, arr.size):
            a, b = arr[i], arr[j]
            if (abs(a["theta"] - b["theta"]) > max_dtheta_deg or v[i] * v[j] <= 0
                    or min(abs(v[i]), abs(v[j])) < min_speed_px_per_us):
                continue
            dt = b["t_mean"] - a["t_mean"]
            dr = b["rho"] - a["rho"]
            if abs(dr - v[i] * dt) <= max_gap_px and abs(dr - v[j] * dt) <= max_gap_px:
                return i, j
    return None


def _stats(theta, rho, t, w) -> tuple:
    sw = w.sum()
    rm, tm = (w @ rho) / sw, (w @ t) / sw
    dt = t - tm
    return (w @ theta) / sw, rm, sw, tm, float(w @ (dt * dt)), float(w @ (dt * (rho - rm)))


def _float_columns(theta, rho, t, weight) -> tuple[np.ndarray, ...]:
    """The spikes' columns as float64, and their weights (1 where None)."""
    th = np.asarray(theta, np.float64)
    w = np.ones(th.size) if weight is None else np.asarray(weight, np.float64)
    return th, np.asarray(rho, np.float64), np.asarray(t, np.float64), w


def follow_motion(lines: np.ndarray, theta, rho, t, weight=None, *, cluster_dtheta_deg=3,
                  cluster_drho_px=3, iterations=3) -> np.ndarray:
    """:func:`follow_motion_reference`, by a numba kernel (the same result, to rounding)."""
    if lines.size == 0:
        return lines
    th, r, tt, w = _float_columns(theta, rho, t, weight)
    start = np.stack([lines[f] for f in LINE_DTYPE.names], axis=1).astype(np.float64)
    stats, ok = follow_kernel(start, th, r, tt, w, cluster_dtheta_deg + 0.5,
                              cluster_drho_px + 0.5, iterations)
    res = np.empty(int(ok.sum()), LINE_DTYPE)
    for i, name in enumerate(LINE_DTYPE.names):
        res[name] = stats[ok, i]
    return res[np.argsort(-res["support"], kind="stable")]


def follow_motion_reference(lines: np.ndarray, theta, rho, t, weight=None, *,
                            cluster_dtheta_deg=3, cluster_drho_px=3,
                            iterations=3) -> np.ndarray:
    """Re-gather each line's spikes in a window that moves with the line.

    :func:`extract_lines` takes spikes within ``±cluster_drho_px`` of a fixed ρ; a line that
    moves further than that in the slot keeps only part of its track, and the drift fitted
    to a track cut in ρ reads low (a regression on a truncated response). Here each line
    (strongest first) takes the spikes within the window about ``ρ̄ + v·(t − t̄)``, its own
    drift ``v``, and refits; ``iterations`` times. A spike belongs to one line at most.

    Parameters
    ----------
    lines : (K,) LINE_DTYPE ndarray
        From :func:`extract_lines` of the same spikes.
    theta, rho, t, weight : (N,) ndarray
        The spikes (one polarity), as given to :func:`extract_lines`.

    Returns
    -------
    lines : (K',) LINE_DTYPE ndarray
        Strongest first; lines left without spikes are dropped.
    """
    if lines.size == 0:
        return lines
    th, r, tt, w = _float_columns(theta, rho, t, weight)
    taken = np.zeros(th.size, bool)
    out = []
    for line in lines:
        cur = tuple(line.tolist())
        member = np.zeros(th.size, bool)
        for _ in range(iterations):
            v = cur[5] / cur[4] if cur[4] > 0 else 0.0
            member = (~taken & (np.abs(th - cur[0]) <= cluster_dtheta_deg + 0.5)
                      & (np.abs(r - cur[1] - v * (tt - cur[3])) <= cluster_drho_px + 0.5))
            if not member.any():
                break
            cur = _stats(th[member], r[member], tt[member], w[member])
        if member.any():
            taken |= member
            out.append(cur)
    res = np.array(out, LINE_DTYPE)
    return res[np.argsort(-res["support"], kind="stable")]
