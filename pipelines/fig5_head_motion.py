"""Figure 5 of the paper (``fig5_head_motion.png``): the head's lateral swing and its spectrum.

The head's lateral trajectory while going straight (:func:`read_head_trajectory`), the
sinusoid reconstructed by :func:`eventkit.perception.headmotion.analyse_head_motion`, and its
amplitude
spectrum (:func:`eventkit.perception.headmotion.amplitude_spectrum`) with the dominant peak marked,
compared with the paper's 0.112 m at 0.319 Hz (Sect. 6). Lateral positions are m, + to the
right of the direction of travel (:func:`eventkit.perception.headmotion.lateral_line`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from eventkit.errors import EventkitError
from eventkit.io.replayfile import read_dataset
from eventkit.io.schema import GROUND_TRUTH, HEADMOTION, ROBOT, h5path, online, rooted
from eventkit.perception.headmotion import (
    HeadMotion,
    amplitude_spectrum,
    analyse_head_motion,
    lateral_line,
)
from pipelines.fig_common import Missing, new_figure, xy_columns

PAPER_HEAD_AMPLITUDE_M = 0.112
"""The paper's head-swing amplitude, m (Sect. 6, Fig. 5)."""
PAPER_HEAD_FREQUENCY_HZ = 0.319
"""The paper's head-swing frequency, Hz (Sect. 6, Fig. 5)."""

CALIBRATION = online(HEADMOTION)
"""The recording's straight calibration crawl (datasets ``t``, ``lateral``; attributes
``frequency_hz``, ``amplitude_m``), the source Figure 5 prefers."""

MIN_STRAIGHT_S = 10.0
"""Shortest stretch of ``/robot/command == 0`` used for Figure 5 from ground truth, s (about
three gait periods at 0.32 Hz); shorter: the whole trajectory is used."""


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of True in ``mask`` ((0, 0) when none)."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    if edges.size == 0:
        return 0, 0
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


@dataclass(frozen=True, kw_only=True, eq=False)
class HeadTrajectory:
    """The head's lateral trajectory for Figure 5."""

    t_us: np.ndarray
    """(N,) int64: sample times, µs."""
    lateral_m: np.ndarray
    """(N,) float64: the camera's signed distance from its mean path, m (+ right)."""
    source: str
    """Where it came from, in words (dataset path and what the stretch is)."""
    stored_frequency_hz: float | None = None
    """The calibration's own frequency (``/online/headmotion`` attrs), Hz, if stored."""
    stored_amplitude_m: float | None = None
    """The calibration's own amplitude, m, if stored."""


def read_head_trajectory(rec_h5) -> HeadTrajectory:
    """The head's lateral trajectory while going straight, from a recording.

    Preferred: the straight calibration crawl stored in ``/online/headmotion`` (datasets
    ``t``, ``lateral``; attrs ``frequency_hz``, ``amplitude_m``), the trajectory the
    controller's Eq. 5 model was fitted to. Otherwise ``/ground_truth/camera_pos`` across the
    mean path (:func:`eventkit.perception.headmotion.lateral_line`), over the longest stretch of at
    least :data:`MIN_STRAIGHT_S` with ``/robot/command == 0``, else over the whole run.

    Raises
    ------
    Missing
        Neither source is in the file.
    """
    t = read_dataset(rec_h5, h5path(CALIBRATION, "t"))
    lat = read_dataset(rec_h5, h5path(CALIBRATION, "lateral"))
    if t is not None and lat is not None and len(t) >= 8 and len(t) == len(lat):
        attrs = rec_h5[CALIBRATION].attrs
        f = attrs.get("frequency_hz")
        a = attrs.get("amplitude_m")
        return HeadTrajectory(
            t_us=t.astype(np.int64), lateral_m=lat.astype(np.float64),
            source=f"{rooted(CALIBRATION)}: the straight calibration crawl",
            stored_frequency_hz=None if f is None else float(f),
            stored_amplitude_m=None if a is None else float(a))
    traj = read_ground_truth_lateral(rec_h5, straight=True)
    if traj is None:
        raise Missing("no head trajectory: neither /online/headmotion/{t,lateral} nor a "
                       "moving /ground_truth/camera_pos (with >= 8 samples)")
    return traj


def read_ground_truth_lateral(rec_h5, *, straight: bool = True) -> HeadTrajectory | None:
    """The camera's lateral offset across its mean path from ``/ground_truth/camera_pos``.

    With ``straight``, only the longest stretch of at least :data:`MIN_STRAIGHT_S` with
    ``/robot/command == 0`` when there is one; else (or without ``straight``) the whole run.
    ``None`` when the file has no (moving) ground-truth camera position.
    """
    camera = h5path(GROUND_TRUTH, "camera_pos")
    gt_t, xy = read_dataset(rec_h5, h5path(GROUND_TRUTH, "t")), xy_columns(rec_h5, camera)
    if gt_t is None or xy is None or min(len(gt_t), len(xy)) < 8:
        return None
    n = min(len(gt_t), len(xy))
    gt_t, xy = gt_t[:n].astype(np.int64), xy[:n]
    what = "the whole run, turns included"
    rt = read_dataset(rec_h5, h5path(ROBOT, "t"))
    rc = read_dataset(rec_h5, h5path(ROBOT, "command"))
    if straight and rt is not None and rc is not None and len(rt) and len(rt) == len(rc):
        k = np.clip(np.searchsorted(rt, gt_t, side="right") - 1, 0, len(rc) - 1)
        a, b = _longest_run(rc[k] == 0)
        if b - a >= 8 and (gt_t[b - 1] - gt_t[a]) * 1e-6 >= MIN_STRAIGHT_S:
            gt_t, xy = gt_t[a:b], xy[a:b]
            what = f"straight stretch {gt_t[0] * 1e-6:.1f}-{gt_t[-1] * 1e-6:.1f} s"
    if np.linalg.norm(xy[-1] - xy[0]) < 1e-6:
        return None
    return HeadTrajectory(t_us=gt_t, lateral_m=lateral_line(gt_t, xy),
                          source=f"{rooted(camera)}, {what}")


def plot_head_motion(traj: HeadTrajectory, motion: HeadMotion,
                     tracking: HeadTrajectory | None = None,
                     tracking_motion: HeadMotion | None = None) -> Figure:
    """Figure 5: trajectory with the reconstructed sinusoid (top), amplitude spectrum (bottom).

    ``motion`` is :func:`eventkit.perception.headmotion.analyse_head_motion` of ``traj``.
    ``tracking``
    (with its analysis ``tracking_motion``), when given, is a second trajectory whose spectrum
    is drawn in grey for comparison (the tracking run's own ground truth).
    """
    fig = new_figure(9.0, 6.8)
    top, bottom = fig.subplots(2, 1, height_ratios=[1.1, 1.0])
    ts = traj.t_us * 1e-6
    top.plot(ts, traj.lateral_m, color="tab:blue", lw=1.2, label="head (camera) trajectory")
    top.plot(ts, motion.reconstructed, color="tab:orange", lw=1.2, ls="--",
             label=f"reconstructed: {motion.amplitude_m:.3f} m · "
                   f"sin(2π·{motion.frequency_hz:.3f} Hz·t + φ)")
    top.axhline(0, color="0.6", lw=0.6)
    calibration = traj.source.startswith(rooted(CALIBRATION))
    top.set(xlabel="time in the calibration crawl (s)" if calibration else "time (s)",
            ylabel="lateral offset (m, + right)",
            title=f"Head's lateral trajectory while going straight\n({traj.source})")
    top.legend(loc="upper center", ncol=2, fontsize=8, framealpha=0.9)
    lim = max(float(np.max(np.abs(traj.lateral_m))), PAPER_HEAD_AMPLITUDE_M)
    top.set_ylim(-1.25 * lim, 1.6 * lim)
    top.grid(alpha=0.3)

    freqs, amp = amplitude_spectrum(traj.t_us, traj.lateral_m)
    fmax = min(float(freqs[-1]), max(2.0, 4 * motion.frequency_hz))
    keep = freqs <= fmax
    bottom.plot(freqs[keep], amp[keep], color="tab:blue", lw=1.2,
                label="amplitude spectrum (Hann window)")
    if tracking is not None and tracking_motion is not None:
        f2, a2 = amplitude_spectrum(tracking.t_us, tracking.lateral_m)
        k2 = f2 <= fmax
        bottom.plot(f2[k2], a2[k2], color="0.55", lw=1.0,
                    label=f"tracking run ({tracking.source.split(', ', 1)[-1]}): "
                          f"{tracking_motion.frequency_fft_hz:.3f} Hz, "
                          f"{tracking_motion.amplitude_fft_m:.3f} m")
    bottom.plot([motion.frequency_fft_hz], [motion.amplitude_fft_m], "o", ms=8,
                mfc="none", mec="tab:orange", mew=2,
                label=f"peak: {motion.frequency_fft_hz:.3f} Hz, {motion.amplitude_fft_m:.3f} m")
    bottom.plot([PAPER_HEAD_FREQUENCY_HZ], [PAPER_HEAD_AMPLITUDE_M], "x", ms=9, mew=2,
                color="tab:red", label=f"paper: {PAPER_HEAD_FREQUENCY_HZ} Hz, "
                                       f"{PAPER_HEAD_AMPLITUDE_M} m")
    bottom.annotate(f"{motion.frequency_fft_hz:.3f} Hz\n{motion.amplitude_fft_m:.3f} m",
                    (motion.frequency_fft_hz, motion.amplitude_fft_m), xytext=(14, -4),
                    textcoords="offset points", fontsize=9, color="tab:orange", va="top")
    bottom.set(xlabel="frequency (Hz)", ylabel="amplitude (m)", xlim=(0, fmax),
               ylim=(0, 1.25 * max(float(amp[keep].max()), PAPER_HEAD_AMPLITUDE_M)),
               title="FFT of the trajectory")
    bottom.legend(loc="upper right", fontsize=8, framealpha=0.9)
    bottom.grid(alpha=0.3)
    lines = [f"sine fit: {motion.frequency_hz:.3f} Hz, {motion.amplitude_m:.3f} m "
             f"(residual {motion.rms_residual_m * 100:.1f} cm rms)",
             f"paper: {PAPER_HEAD_FREQUENCY_HZ} Hz, {PAPER_HEAD_AMPLITUDE_M} m"]
    if traj.stored_frequency_hz is not None and traj.stored_amplitude_m is not None:
        lines.insert(1, f"stored calibration: {traj.stored_frequency_hz:.3f} Hz, "
                        f"{traj.stored_amplitude_m:.3f} m")
    bottom.text(0.99, 0.40, "\n".join(lines), transform=bottom.transAxes, ha="right",
                va="top", fontsize=8, bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"})
    return fig


def figure(rec_h5, replay_h5=None) -> tuple[Figure, dict]:
    """Figure 5 and the data it was drawn from (``replay_h5`` is not used)."""
    traj = read_head_trajectory(rec_h5)
    try:
        motion = analyse_head_motion(traj.t_us, traj.lateral_m)
    except EventkitError as e:
        raise Missing(f"head-motion analysis failed on {traj.source}: {e}") from e
    tracking = tracking_motion = None
    if traj.source.startswith(rooted(CALIBRATION)):
        tracking = read_ground_truth_lateral(rec_h5, straight=False)
        try:
            tracking_motion = None if tracking is None else analyse_head_motion(
                tracking.t_us, tracking.lateral_m)
        except EventkitError:
            tracking = None  # too short a run for a spectrum: draw the calibration only
    sources = {"trajectory": traj.source, "frequency_hz": motion.frequency_hz,
               "amplitude_m": motion.amplitude_m}
    if tracking_motion is not None:
        sources |= {"tracking": tracking.source,
                    "tracking_frequency_hz": tracking_motion.frequency_hz,
                    "tracking_amplitude_m": tracking_motion.amplitude_m}
    return plot_head_motion(traj, motion, tracking, tracking_motion), sources
