"""The measured comparison of the pole methods in ``docs/algorithms.md``, reproducibly.

The detectors (:data:`DETECTORS`): Algorithm 2 as the paper words it (``method="paper"``) and
ours (``method="robust"``, with two ablations), on the spiking Hough network's spikes
(:class:`eventkit.snn.HoughSNN`), and the same two pole rules on the OpenCV frame baseline's
lines (:mod:`eventkit.framehough`). Two kinds of data:

- **Synthetic** scenes with ground truth: a dark vertical pole of known width sweeping
  sideways, plus thin moving stripes (the "width-2 poles" that fool the paper's rule) and
  uniform noise. Scenes *clean*, *clutter* and *floor* (:data:`SCENES`).
- **Real**: the DVS128 pen recording ``dvs128_pen_sweeps.aedat``. Without ground truth, the
  reference per slot is computed from the events alone, independently of any Hough step: a
  motion-compensated (contrast-maximisation) estimate of the pen's column at the slot's end
  and its width, and the plain centroid of the events near row 64 (a mid-slot position).

Run ``python -m pipelines.pole_comparison [--out DIR]`` to print the tables; with ``--out`` the
tables are also written as CSV files, with the configuration as JSON beside them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from eventkit._version import __version__
from eventkit.events import make_events
from eventkit.framehough import FrameHough, FrameHoughConfig
from eventkit.importers import open_source
from eventkit.pole import PoleConfig, detect_poles
from eventkit.snn import HoughSNN, SNNConfig

SLOT_US = 50_000
"""The time slot of every detector here, µs (the default ``slot_ms`` of 50 ms)."""

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("EVENTKIT_TEST_DATA") or os.environ.get("EVENTKIT_SHARED_DATA")
                   or REPO.parent / "shared" / "data")
"""The real recordings, found as the tests find them: ``$EVENTKIT_TEST_DATA`` (older name
``$EVENTKIT_SHARED_DATA``), by default ``../shared/data`` beside the checkout."""
PEN_RECORDING = SHARED_DATA / "dvs128_pen_sweeps.aedat"

DETECTORS: dict[str, tuple[str, PoleConfig]] = {
    "paper": ("snn", PoleConfig(method="paper")),
    "robust": ("snn", PoleConfig()),
    "robust, network edges only": ("snn", PoleConfig(refine_events=False)),
    "robust, no drift correction": ("snn", PoleConfig(drift_correction=False)),
    "robust, column at slot middle": ("snn", PoleConfig(column_at_slot_end=False)),
    "opencv + paper": ("opencv", PoleConfig(method="paper")),
    "opencv + robust": ("opencv", PoleConfig()),
}
"""Detector name -> (lines from ``"snn"`` or ``"opencv"``, the pole detector's config)."""


@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """A synthetic scene around the sweeping pole."""

    stripes_per_s: float
    """Mean number of stripes appearing per second (Poisson)."""
    noise_hz: float
    """Uniform noise events per second, whole sensor."""
    pole_rows: tuple[int, int] = (0, 128)
    """Rows ``[a, b)`` the pole covers (``(0, 70)``: a pole ending at the horizon, 2.5 m)."""
    stripe_length_px: tuple[float, float] = (20.0, 120.0)
    """Range of a stripe's length along itself, px (uniform)."""
    stripe_fill: tuple[float, float] = (0.3, 0.9)
    """Range of the fraction of a stripe's pixels that give events (texture), uniform."""
    stripe_min_row: int = 0
    """Stripes give events only at rows >= this (66: floor texture below the horizon)."""
    stripe_width_px: tuple[float, float] = (1.0, 3.0)
    """Range of a stripe's width, px (uniform)."""
    stripe_speed_px_s: tuple[float, float] = (20.0, 80.0)
    """Range of a stripe's speed along its normal, px/s (uniform, random sign)."""
    stripe_life_s: tuple[float, float] = (0.2, 1.0)
    """Range of how long a stripe moves, s (uniform)."""


SCENES = {
    "clean": SceneConfig(stripes_per_s=6, noise_hz=3_000),
    "clutter": SceneConfig(stripes_per_s=60, noise_hz=20_000, pole_rows=(0, 70)),
    "floor": SceneConfig(stripes_per_s=150, noise_hz=20_000, pole_rows=(0, 70),
                         stripe_length_px=(100.0, 180.0), stripe_fill=(0.8, 1.0),
                         stripe_min_row=66),
}
"""The synthetic scenes of ``docs/algorithms.md``."""


@dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """The pole's sideways sweep and how its edges make events."""

    duration_s: float = 4.0
    """Length of one synthetic case, s."""
    centre_px: float = 64.0
    """Mean column of the pole's centre, px."""
    amplitude_px: float = 35.0
    """Amplitude of the sinusoidal sweep, px (up to 70 px/s at 0.32 Hz)."""
    frequency_hz: float = 0.32
    """Sweep frequency, Hz (the paper's head swing)."""
    step_us: int = 250
    """Time step at which the edges' positions are sampled, µs."""
    events_per_crossing: int = 2
    """Events each pixel of an edge gives when the edge crosses its centre."""
    drop: float = 0.2
    """Probability that a pixel gives no events at a crossing."""
    jitter_us: float = 500.0
    """Mean of the exponential delay of every event, µs."""
    profile: str = "sine"
    """``sine`` (the head swing above) or ``accelerating``: from rest to ``peak_speed_px_s``
    within ``ramp_s``, back to rest within ``ramp_s``, and the same the other way, over and
    over (a hand-held object swept to and fro on a DVS128)."""
    peak_speed_px_s: float = 300.0
    """``accelerating``: the peak speed, px/s."""
    ramp_s: float = 0.3
    """``accelerating``: time from rest to the peak speed, s (acceleration 1000 px/s²)."""


@dataclass(frozen=True, kw_only=True)
class ReferenceConfig:
    """The per-slot reference for the real recording (no ground truth there)."""

    row: float = 64.0
    """Row at which the pen's column is measured, px (the pole detector's)."""
    band_px: int = 16
    """Motion compensation uses the events within this many rows of ``row``."""
    max_speed_px_s: float = 400.0
    """Velocities searched: -max..+max px/s ..."""
    speed_step_px_s: float = 5.0
    """... in steps of this."""
    max_slope: float = 0.6
    """Tilts searched (column change per row): -max..+max ..."""
    slope_step: float = 0.03
    """... in steps of this."""
    min_events: int = 200
    """Fewest events in the band for a reference."""
    min_polarity_events: int = 30
    """Fewest events of each polarity in the band for a reference."""
    peak_halfwidth_px: int = 2
    """An edge's column is the mean of its warped histogram within this of its peak."""
    centroid_band_px: int = 8
    """The centroid is the median column of the events within this many rows of ``row``."""
    sensor_width: int = 128
    """A reference needs both edges inside columns 0…sensor_width − 1 at the slot's end (a
    pen leaving the sensor has an edge that cannot be measured)."""


@dataclass(frozen=True, kw_only=True)
class ComparisonConfig:
    """Everything the comparison depends on (stored as JSON beside its tables)."""

    seeds: int = 3
    """Synthetic seeds per scene and width (seed ``s`` seeds ``numpy.random.default_rng``)."""
    widths_px: tuple[float, ...] = (4.0, 8.0, 12.0, 20.0)
    """Pole widths of the synthetic cases, px."""
    scenes: dict[str, SceneConfig] = field(default_factory=lambda: dict(SCENES))
    """The synthetic scenes, by name."""
    sweep: SweepConfig = field(default_factory=SweepConfig)
    """The pole's sweep in the synthetic cases."""
    accelerating: SweepConfig = field(default_factory=lambda: SweepConfig(
        profile="accelerating", duration_s=2.4))
    """The accelerating sweep of the fast-motion cases (:func:`accelerating_comparison`)."""
    detectors: tuple[str, ...] = tuple(DETECTORS)
    """Names in :data:`DETECTORS` to run."""
    min_speed_px_s: float = 10.0
    """Synthetic slots count only where the pole moves faster than this (at the slot's
    middle): a still pole gives no events."""
    good_column_px: float = 2.0
    """A pole is *good* if its column is within this of the reference ..."""
    good_width_px: float = 1.0
    """... and its width within this."""
    within_px: float = 3.0
    """``within``: the share of slots whose pole's column is within this of the reference,
    px (the real pen sweep's target: 0.90 of the moving slots within 3 px)."""
    recording: str = str(PEN_RECORDING)
    """The real recording."""
    vertical_s: tuple[float, float] = (13.85, 15.7)
    """The pen's vertical sweeps, s after the first event: the slots evaluated."""
    horizontal_s: tuple[tuple[float, float], ...] = ((9.2, 12.5), (16.3, 17.5))
    """Times the pen is held horizontally (no vertical pole), s after the first event."""
    min_events: int = 500
    """Slots with fewer events are not evaluated as vertical or horizontal."""
    quiet_events: int = 200
    """Slots with fewer events are *quiet*."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """The real recording's per-slot reference."""


# --------------------------------------------------------------------------------------
# Synthetic scenes
# --------------------------------------------------------------------------------------


def sweep_column(t_us, sweep: SweepConfig):
    """The pole's true centre column at times ``t_us``.

    Parameters
    ----------
    t_us : float or ndarray
        Times, µs.
    sweep : SweepConfig

    Returns
    -------
    column : float or ndarray
        ``centre + amplitude·sin(2π·f·t)``, px.

    Examples
    --------
    >>> float(sweep_column(0, SweepConfig()))
    64.0
    """
    t_s = np.asarray(t_us, np.float64) * 1e-6
    if sweep.profile == "accelerating":
        # a triangle wave of velocity: u in [0, 4) ramps; its integral P runs 0 -> 1 -> 0
        span = sweep.peak_speed_px_s * sweep.ramp_s
        u = np.mod(t_s / sweep.ramp_s, 4.0)
        half = np.where(u < 2, u, u - 2)
        p = np.where(half < 1, half ** 2 / 2, 1 - (2 - half) ** 2 / 2)
        return sweep.centre_px - span / 2 + span * np.where(u < 2, p, 1 - p)
    phase = 2 * np.pi * sweep.frequency_hz * t_s
    return sweep.centre_px + sweep.amplitude_px * np.sin(phase)


def edge_crossings(t_us: np.ndarray, position: np.ndarray):
    """When a vertical edge sampled at ``t_us`` crosses pixel centres (integer columns).

    Parameters
    ----------
    t_us, position : (N,) float ndarray
        Sample times (µs) and the edge's column there (px); it must move less than 1 px per
        sample.

    Returns
    -------
    t : (M,) float ndarray
        Crossing times, µs (linear interpolation between samples).
    column : (M,) int64 ndarray
        The pixel column crossed.
    increasing : (M,) bool ndarray
        Whether the edge was moving to the right.

    Examples
    --------
    >>> t, c, up = edge_crossings(np.array([0.0, 10.0, 20.0]), np.array([0.5, 1.5, 0.5]))
    >>> t.tolist(), c.tolist(), up.tolist()
    ([5.0, 15.0], [1, 1], [True, False])
    """
    cell = np.floor(position)
    if np.any(np.abs(np.diff(cell)) > 1):
        raise ValueError("edge_crossings: the edge moves 1 px or more per sample; sample finer")
    k = np.flatnonzero(cell[1:] != cell[:-1])
    column = np.maximum(cell[k], cell[k + 1])
    frac = (column - position[k]) / (position[k + 1] - position[k])
    t = t_us[k] + frac * (t_us[k + 1] - t_us[k])
    return t, column.astype(np.int64), position[k + 1] > position[k]


def _edge_events(t_us, position, rows, on_when_increasing, sweep, rng):
    """(t, x, y, p) columns of one moving vertical edge over ``rows``."""
    t, col, up = edge_crossings(t_us, position)
    inside = (col >= 0) & (col < 128)
    t, col, up = t[inside], col[inside], up[inside]
    c, r = np.nonzero(rng.random((t.size, rows.size)) >= sweep.drop)
    c, r = np.repeat(c, sweep.events_per_crossing), np.repeat(r, sweep.events_per_crossing)
    return (t[c] + rng.exponential(sweep.jitter_us, c.size), col[c], rows[r],
            up[c] == on_when_increasing)


def pole_events(width_px: float, scene: SceneConfig, sweep: SweepConfig, rng):
    """Event columns of the dark pole's two edges on the 128 × 128 sensor.

    When the dark pole moves right its trailing (left) edge turns pixels brighter (ON) and
    its leading edge darker (OFF); moving left, the reverse (as
    :func:`eventkit.synthetic.pole_pair`).

    Parameters
    ----------
    width_px : float
        Distance between the edges, px.
    scene : SceneConfig
        Its ``pole_rows`` are the rows the pole covers.
    sweep : SweepConfig
    rng : numpy.random.Generator

    Returns
    -------
    t, x, y, p : (N,) ndarray
        Unsorted float times (µs), columns, rows and polarities (True = ON).
    """
    t = np.arange(0, sweep.duration_s * 1e6 + sweep.step_us, sweep.step_us, np.float64)
    centre = sweep_column(t, sweep)
    rows = np.arange(*scene.pole_rows)
    left = _edge_events(t, centre - width_px / 2, rows, True, sweep, rng)
    right = _edge_events(t, centre + width_px / 2, rows, False, sweep, rng)
    return tuple(np.concatenate(pair) for pair in zip(left, right, strict=True))


def _one_stripe(scene: SceneConfig, duration_us: float, jitter_us: float, rng):
    """(t, x, y, p) of one dark stripe moving along its normal for a while."""
    yy, xx = (a.ravel() for a in np.mgrid[0:128, 0:128])
    th = np.deg2rad(rng.uniform(0, 180))
    d = xx * np.sin(th) + yy * np.cos(th)
    along = xx * np.cos(th) - yy * np.sin(th)
    half = rng.uniform(*scene.stripe_width_px) / 2
    v = rng.choice([-1, 1]) * rng.uniform(*scene.stripe_speed_px_s) * 1e-6  # px/µs
    t0 = rng.uniform(0, duration_us)
    life = rng.uniform(*scene.stripe_life_s) * 1e6
    r0 = rng.uniform(d.min(), d.max())
    keep = (rng.random(d.size) < rng.uniform(*scene.stripe_fill)) & (yy >= scene.stripe_min_row)
    keep &= np.abs(along - rng.uniform(along.min(), along.max())) < rng.uniform(
        *scene.stripe_length_px) / 2
    parts = []
    for edge, on in ((-half, v > 0), (half, v < 0)):  # a dark stripe: trailing edge ON
        tc = t0 + (d - (r0 + edge)) / v
        m = keep & (tc >= t0) & (tc <= t0 + life)
        parts.append((tc[m] + rng.exponential(jitter_us, m.sum()), xx[m], yy[m],
                      np.full(m.sum(), on)))
    return tuple(np.concatenate(pair) for pair in zip(*parts, strict=True))


def stripe_events(scene: SceneConfig, sweep: SweepConfig, rng):
    """Event columns of the scene's stripes: thin dark lines at random angles, each moving
    along its normal, whose two edges look like a width-2 pole.

    Parameters
    ----------
    scene : SceneConfig
    sweep : SweepConfig
        Its ``duration_s`` and ``jitter_us`` apply.
    rng : numpy.random.Generator

    Returns
    -------
    t, x, y, p : (N,) ndarray
        As :func:`pole_events`.
    """
    n = rng.poisson(scene.stripes_per_s * sweep.duration_s)
    parts = [_one_stripe(scene, sweep.duration_s * 1e6, sweep.jitter_us, rng) for _ in range(n)]
    if not parts:
        return tuple(np.empty(0) for _ in range(4))
    return tuple(np.concatenate(col) for col in zip(*parts, strict=True))


def synthetic_events(scene: SceneConfig, width_px: float, sweep: SweepConfig, rng):
    """One synthetic case: the pole, the stripes and uniform noise, as a sorted event array.

    Parameters
    ----------
    scene : SceneConfig
    width_px : float
        The pole's width, px.
    sweep : SweepConfig
    rng : numpy.random.Generator or int
        Randomness; the same seed gives the same events.

    Returns
    -------
    events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
    """
    rng = np.random.default_rng(rng)
    pole = pole_events(width_px, scene, sweep, rng)
    stripes = stripe_events(scene, sweep, rng)
    n = rng.poisson(scene.noise_hz * sweep.duration_s)
    noise = (rng.uniform(0, sweep.duration_s * 1e6, n), rng.integers(0, 128, n),
             rng.integers(0, 128, n), rng.integers(0, 2, n))
    t, x, y, p = (np.concatenate(c) for c in zip(pole, stripes, noise, strict=True))
    order = np.argsort(t, kind="stable")
    return make_events(np.rint(t[order]).astype(np.int64), x[order], y[order], p[order])


def synthetic_truth(width_px: float, sweep: SweepConfig) -> pd.DataFrame:
    """Ground truth per slot of a synthetic case.

    Returns
    -------
    truth : DataFrame
        ``slot`` (index ``k``: ``k·50 ms ≤ t < (k+1)·50 ms``), ``column`` (px, at the slot's
        end, the time a pole is stamped), ``width`` (px) and ``speed`` (|px/s| at the
        slot's middle).
    """
    k = np.arange(int(sweep.duration_s * 1e6 // SLOT_US))
    mid = (k + 0.5) * SLOT_US
    speed = np.abs(sweep_column(mid + 500, sweep) - sweep_column(mid - 500, sweep)) / 1e-3
    return pd.DataFrame({"slot": k, "column": sweep_column((k + 1) * SLOT_US, sweep),
                         "width": float(width_px), "speed": speed})


# --------------------------------------------------------------------------------------
# Detection and scoring
# --------------------------------------------------------------------------------------


def run_detectors(events: np.ndarray, names) -> dict[str, np.ndarray]:
    """Run the named detectors (:data:`DETECTORS`) over a whole event array.

    The network and the frame baseline each run once, however many pole rules use them.

    Returns
    -------
    poles : dict of name -> (M,) POLE_DTYPE ndarray
    """
    makers = {"snn": lambda: HoughSNN().process(events),
              "opencv": lambda: FrameHough().finish_with(events)}
    lines = {src: makers[src]() for src in {DETECTORS[n][0] for n in names}}
    return {n: detect_poles(lines[DETECTORS[n][0]], DETECTORS[n][1], events=events)
            for n in names}


def match_slots(poles: np.ndarray, slots, column, width) -> pd.DataFrame:
    """Each evaluated slot's pole, if any, and its errors against a reference.

    Parameters
    ----------
    poles : (M,) POLE_DTYPE ndarray
        One detector's poles (a pole stamped ``t`` belongs to slot ``t // 50 ms − 1``). Poles
        with no column (a horizontal centre line, NaN) count as no pole.
    slots, column, width : (K,) array_like
        The slots to evaluate and their reference column (px) and width (px).

    Returns
    -------
    DataFrame
        ``slot``, ``detected`` (bool), ``column_error`` (|px|), ``width_error`` (signed px,
        pole − reference), ``width`` (the pole's, px); NaN where nothing was detected.
    """
    poles = poles[np.isfinite(poles["offset"])]
    got = pd.DataFrame({"offset": poles["offset"], "width": poles["width"]},
                       index=poles["t"] // SLOT_US - 1).reindex(np.asarray(slots, np.int64))
    off, w = got["offset"].to_numpy(np.float64), got["width"].to_numpy(np.float64)
    return pd.DataFrame({"slot": got.index, "detected": np.isfinite(off),
                         "column_error": np.abs(off - np.asarray(column, np.float64)),
                         "width_error": w - np.asarray(width, np.float64), "width": w})


def metrics(matched: pd.DataFrame, cfg: ComparisonConfig) -> pd.Series:
    """The comparison's metrics over a set of slots (pooled).

    Returns
    -------
    Series
        ``slots``; ``det`` (fraction with a pole); ``good`` (fraction with a pole whose column
        is within ``good_column_px`` and width within ``good_width_px``); median and 90th
        percentile of the absolute column error (``col_med``, ``col_p90``) and width error
        (``w_med``, ``w_p90``) over the detections, and the median signed width error
        (``w_bias``).
    """
    d = matched[matched["detected"]]
    good = (d["column_error"] <= cfg.good_column_px) & (d["width_error"].abs()
                                                        <= cfg.good_width_px)

    def q(x, p):
        return float(np.quantile(x, p)) if len(x) else np.nan

    within = (d["column_error"] <= cfg.within_px).sum() / max(len(matched), 1)
    return pd.Series({"slots": len(matched), "det": matched["detected"].mean(),
                      "good": good.sum() / max(len(matched), 1), "within": within,
                      "col_med": q(d["column_error"], 0.5), "col_p90": q(d["column_error"], 0.9),
                      "w_med": q(d["width_error"].abs(), 0.5),
                      "w_p90": q(d["width_error"].abs(), 0.9),
                      "w_bias": q(d["width_error"], 0.5)})


def summarise(per_slot: pd.DataFrame, by: list[str], cfg: ComparisonConfig) -> pd.DataFrame:
    """:func:`metrics` of per-slot results grouped by ``by`` (slots pooled in each group)."""
    groups = per_slot.groupby(by, sort=False)[["detected", "column_error", "width_error"]]
    return groups.apply(lambda g: metrics(g, cfg)).reset_index().astype({"slots": int})


# --------------------------------------------------------------------------------------
# The synthetic comparison
# --------------------------------------------------------------------------------------


def synthetic_case(scene: str, seed: int, width_px: float, cfg: ComparisonConfig,
                   sweep: SweepConfig | None = None) -> pd.DataFrame:
    """Per-slot results of every configured detector on one synthetic case.

    Only slots where the pole moves faster than ``cfg.min_speed_px_s`` are evaluated.

    Returns
    -------
    DataFrame
        :func:`match_slots`'s columns plus ``scene``, ``seed``, ``width_px``, ``detector``.
    """
    sweep = cfg.sweep if sweep is None else sweep
    events = synthetic_events(cfg.scenes[scene], width_px, sweep, seed)
    truth = synthetic_truth(width_px, sweep)
    truth = truth[truth["speed"] > cfg.min_speed_px_s]
    parts = []
    for name, poles in run_detectors(events, cfg.detectors).items():
        m = match_slots(poles, truth["slot"], truth["column"], truth["width"])
        parts.append(m.assign(scene=scene, seed=seed, width_px=width_px, detector=name))
    return pd.concat(parts, ignore_index=True)


def synthetic_comparison(cfg: ComparisonConfig) -> pd.DataFrame:
    """Per-slot results of every detector on every synthetic case (scenes × seeds × widths).

    Returns
    -------
    DataFrame
        See :func:`synthetic_case`; summarise it with :func:`summarise`.
    """
    return pd.concat([synthetic_case(scene, seed, w, cfg) for scene in cfg.scenes
                      for seed in range(cfg.seeds) for w in cfg.widths_px], ignore_index=True)


def accelerating_comparison(cfg: ComparisonConfig) -> pd.DataFrame:
    """:func:`synthetic_comparison` with the accelerating sweep (``cfg.accelerating``)."""
    return pd.concat([synthetic_case(scene, seed, w, cfg, cfg.accelerating)
                      for scene in cfg.scenes for seed in range(cfg.seeds)
                      for w in cfg.widths_px], ignore_index=True)


# --------------------------------------------------------------------------------------
# The real recording
# --------------------------------------------------------------------------------------


def load_events(path, window_s: tuple[float, float] | None = None) -> np.ndarray:
    """All events of a recording (:func:`eventkit.importers.open_source`), optionally only
    those ``window_s`` = (start, end) s after its first event. Times are kept as recorded."""
    events = np.concatenate(list(open_source(path).chunks()))
    if window_s is not None:
        t = (events["t"] - events["t"][0]) * 1e-6
        events = events[(t >= window_s[0]) & (t < window_s[1])]
    return events


def _contrast_fit(x, y, dt_s, ref: ReferenceConfig):
    """The velocity (px/s) and tilt (px/row) whose warp maximises the histogram's contrast."""
    vs = np.arange(-ref.max_speed_px_s, ref.max_speed_px_s + 1e-9, ref.speed_step_px_s)
    slopes = np.arange(-ref.max_slope, ref.max_slope + 1e-9, ref.slope_step)
    nbins, lo = 600, -200  # 1-px bins from column -200, wide enough for any warp
    rows = np.arange(vs.size)[:, None] * nbins
    best = (-1.0, 0.0, 0.0)
    for s in slopes:
        warped = (x - s * (y - ref.row))[None, :] - vs[:, None] * dt_s[None, :]
        b = np.clip(np.floor(warped + 0.5).astype(np.int64) - lo, 0, nbins - 1)
        h = np.bincount((rows + b).ravel(), minlength=vs.size * nbins).reshape(vs.size, nbins)
        contrast = (h.astype(np.float64) ** 2).sum(axis=1)
        i = int(np.argmax(contrast))
        if contrast[i] > best[0]:
            best = (float(contrast[i]), float(vs[i]), float(s))
    return best[1], best[2]


def _peak_column(xw: np.ndarray, halfwidth: int) -> float:
    """Sub-pixel column of the strongest peak of warped columns (3-px smoothed histogram)."""
    h, edges = np.histogram(xw, bins=np.arange(-20.5, 150.5, 1.0))
    centres = edges[:-1] + 0.5
    k = int(np.argmax(np.convolve(h, np.ones(3), "same")))
    sel = np.abs(centres - centres[k]) <= halfwidth
    return float((h[sel] * centres[sel]).sum() / h[sel].sum())


def motion_compensated_reference(events: np.ndarray, t_ref_us: int,
                                 ref: ReferenceConfig) -> dict | None:
    """The pen's column and width at ``t_ref_us`` from one slot's events, by contrast
    maximisation (Gallego et al. 2018), independent of any Hough step.

    The events within ``band_px`` rows of ``row`` are warped to ``t_ref_us`` by a velocity
    and a tilt found by grid search (the maximum of the sum of squares of the 1-px column
    histogram). The OFF and ON edges are the peaks of their own warped histograms.

    Returns
    -------
    dict or None
        ``column`` (the edges' mid-point at ``row``, px), ``width`` (px, perpendicular to the
        tilted pen), ``velocity`` (px/s), ``slope`` (px per row); None if the band has too
        few events or an edge lies outside the sensor.
    """
    e = events[np.abs(events["y"].astype(np.float64) - ref.row) <= ref.band_px]
    on = e["p"] != 0
    if e.size < ref.min_events or min(on.sum(), (~on).sum()) < ref.min_polarity_events:
        return None
    x, y = e["x"].astype(np.float64), e["y"].astype(np.float64)
    dt = (e["t"] - t_ref_us) * 1e-6
    v, s = _contrast_fit(x, y, dt, ref)
    xw = x - s * (y - ref.row) - v * dt
    c_on, c_off = (_peak_column(xw[m], ref.peak_halfwidth_px) for m in (on, ~on))
    if min(c_on, c_off) < 0 or max(c_on, c_off) > ref.sensor_width - 1:
        return None
    return {"column": (c_on + c_off) / 2, "width": abs(c_on - c_off) * np.cos(np.arctan(s)),
            "velocity": v, "slope": s}


def _slot_kind(t_s: float, n: int, cfg: ComparisonConfig) -> str:
    """``vertical``, ``horizontal``, ``quiet`` or ``other`` for a slot starting ``t_s`` s
    after the first event, with ``n`` events, lasting one slot."""
    end = t_s + SLOT_US * 1e-6

    def within(a, b):
        return a <= t_s and end <= b

    if n >= cfg.min_events and within(*cfg.vertical_s):
        return "vertical"
    if n >= cfg.min_events and any(within(a, b) for a, b in cfg.horizontal_s):
        return "horizontal"
    return "quiet" if n < cfg.quiet_events else "other"


def pen_reference(events: np.ndarray, cfg: ComparisonConfig) -> pd.DataFrame:
    """Every slot of the recording: its kind and, for vertical slots, the reference.

    Returns
    -------
    DataFrame
        ``slot``, ``t_s`` (slot start after the first event), ``events``, ``kind``; for
        ``vertical`` slots also ``column``, ``width``, ``velocity``, ``slope`` (from
        :func:`motion_compensated_reference`, at the slot's end), ``column_mid`` (that column
        moved back to the slot's middle with the velocity) and ``centroid`` (the median
        column of the events within ``centroid_band_px`` rows of the reference row, a
        mid-slot position). Vertical slots without a reference are dropped.
    """
    ref = cfg.reference
    k = events["t"] // SLOT_US
    ks, starts = np.unique(k, return_index=True)
    rows = []
    for kk, a, b in zip(ks, starts, np.r_[starts[1:], k.size], strict=True):
        t_s = (kk * SLOT_US - events["t"][0]) * 1e-6
        row = {"slot": int(kk), "t_s": t_s, "events": int(b - a),
               "kind": _slot_kind(t_s, b - a, cfg)}
        if row["kind"] == "vertical":
            e = events[a:b]
            r = motion_compensated_reference(e, (kk + 1) * SLOT_US, ref)
            if r is None:
                continue
            near = np.abs(e["y"].astype(np.float64) - ref.row) <= ref.centroid_band_px
            row.update(r, column_mid=r["column"] - r["velocity"] * SLOT_US / 2 * 1e-6,
                       centroid=float(np.median(e["x"][near])))
        rows.append(row)
    return pd.DataFrame(rows)


def real_comparison(cfg: ComparisonConfig, events: np.ndarray | None = None):
    """Every configured detector on the real recording, against the per-slot reference.

    Parameters
    ----------
    cfg : ComparisonConfig
    events : ndarray, optional
        The recording's events (default: all of ``cfg.recording``); pass a part of it for a
        quick run.

    Returns
    -------
    summary : DataFrame
        Per detector: :func:`metrics` over the vertical slots against the motion-compensated
        reference, plus ``col_vs_centroid`` (median |column − centroid| px), ``width_median``
        (px), ``horizontal`` (fraction of horizontal-pen slots that give a pole) and
        ``quiet`` (the same for quiet slots).
    reference : DataFrame
        :func:`pen_reference`.
    """
    events = load_events(cfg.recording) if events is None else events
    reference = pen_reference(events, cfg)
    vert = reference[reference["kind"] == "vertical"]
    rows = []
    for name, poles in run_detectors(events, cfg.detectors).items():
        m = match_slots(poles, vert["slot"], vert["column"], vert["width"])
        c = match_slots(poles, vert["slot"], vert["centroid"], vert["width"])
        stamped = set((poles["t"] // SLOT_US - 1).tolist())
        rate = {kind: reference.loc[reference["kind"] == kind, "slot"].isin(stamped).mean()
                for kind in ("horizontal", "quiet")}
        rows.append({"detector": name, **metrics(m, cfg),
                     "col_vs_centroid": c["column_error"].median(),
                     "width_median": m["width"].median(), **rate})
    return pd.DataFrame(rows).astype({"slots": int}), reference


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------


def config_json(cfg: ComparisonConfig) -> dict:
    """The whole configuration as plain JSON-able data: the comparison's, the network's,
    the frame baseline's and each detector's pole config, and the eventkit version."""
    return {"comparison": dataclasses.asdict(cfg), "snn": dataclasses.asdict(SNNConfig()),
            "framehough": dataclasses.asdict(FrameHoughConfig()),
            "detectors": {n: {"lines": DETECTORS[n][0],
                              "pole": dataclasses.asdict(DETECTORS[n][1])}
                          for n in cfg.detectors},
            "slot_us": SLOT_US, "eventkit_version": __version__}


def reference_summary(reference: pd.DataFrame) -> str:
    """One paragraph on the real recording's slots and reference (:func:`pen_reference`)."""
    v = reference[reference["kind"] == "vertical"]
    counts = reference["kind"].value_counts().to_dict()
    return (f"slots by kind: {counts}; vertical reference: width median "
            f"{v['width'].median():.2f} px (IQR {v['width'].quantile(0.25):.2f}-"
            f"{v['width'].quantile(0.75):.2f}), speed median {v['velocity'].abs().median():.0f}"
            f" px/s, |column at mid-slot - centroid| median "
            f"{(v['column_mid'] - v['centroid']).abs().median():.2f} px")


def markdown(df: pd.DataFrame, digits: int = 2) -> str:
    """A DataFrame as a Markdown table, floats with ``digits`` decimals."""
    def cell(v):
        return f"{v:.{digits}f}" if isinstance(v, float | np.floating) else str(v)

    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * df.shape[1]]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(False)]
    return "\n".join(lines)


def main(argv=None) -> int:
    """``python -m pipelines.pole_comparison``: print the tables, optionally write them."""
    parser = argparse.ArgumentParser(prog="python -m pipelines.pole_comparison",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, help="folder for the CSV tables and config.json")
    parser.add_argument("--seeds", type=int, default=3, help="synthetic seeds per case")
    parser.add_argument("--duration", type=float, default=4.0, help="synthetic seconds")
    parser.add_argument("--widths", type=float, nargs="+", default=[4.0, 8.0, 12.0, 20.0],
                        help="synthetic pole widths, px")
    parser.add_argument("--scenes", nargs="+", choices=list(SCENES), default=list(SCENES))
    parser.add_argument("--recording", default=str(PEN_RECORDING), help="the pen recording")
    args = parser.parse_args(argv)
    cfg = ComparisonConfig(seeds=args.seeds, widths_px=tuple(args.widths),
                           scenes={s: SCENES[s] for s in args.scenes},
                           sweep=SweepConfig(duration_s=args.duration), recording=args.recording)
    start = time.perf_counter()
    tables = {}
    per_slot = synthetic_comparison(cfg)
    tables["synthetic"] = summarise(per_slot, ["scene", "detector"], cfg)
    tables["synthetic_by_width"] = summarise(per_slot, ["detector", "width_px"], cfg)
    fast = accelerating_comparison(cfg)
    tables["accelerating"] = summarise(fast, ["scene", "width_px", "detector"], cfg)
    if Path(cfg.recording).is_file():
        tables["real"], tables["real_reference"] = real_comparison(cfg)
    else:
        print(f"(skipping the real recording: {cfg.recording} not found)")
    for name in ("synthetic", "synthetic_by_width", "accelerating", "real"):
        if name in tables:
            print(f"\n## {name}\n\n{markdown(tables[name])}")
    if "real_reference" in tables:
        print(f"\n{reference_summary(tables['real_reference'])}")
    print(f"\n{time.perf_counter() - start:.1f} s")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        tables["synthetic_slots"] = per_slot
        for name, table in tables.items():
            table.to_csv(args.out / f"{name}.csv", index=False)
        (args.out / "config.json").write_text(json.dumps(config_json(cfg), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
