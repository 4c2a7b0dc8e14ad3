"""Metrics of one replayed recording against the simulator's ground truth: one table row.

:func:`recording_metrics` reads a simulated recording and its replay (``eventkit replay``)
and returns one flat dict; :func:`metrics_table` stacks rows into a DataFrame and
:func:`write_table` writes it as CSV or JSON. Every metric is defined in ``docs/metrics.md``;
the functions it is built from (:func:`pole_detection`, :func:`pole_errors`,
:func:`depth_errors`, :func:`command_agreement`, :func:`headmotion_metrics`) take plain arrays.

Notes
-----
Times are integer µs relative to the recording's ``t_offset``; columns px from the left edge
(64 = the optical axis, as the pole detector's ``offset``); depths m. Ground truth, sampled
every 10 ms, is interpolated linearly to the time asked for. A metric that cannot be computed
(no detection, no such group) is NaN in the row (empty in CSV, ``null`` in JSON).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from eventkit.errors import CorruptFileError, EventkitError, printable
from eventkit.io.publish import written_atomically
from eventkit.io.recording import Recording
from eventkit.io.replayfile import ReplayFile, group_columns, plain
from eventkit.io.schema import CONTROL, DEPTH, GROUND_TRUTH, HEADMOTION, POLE, SCENE, h5path, online
from eventkit.perception.stage import BUILT_IN
from pipelines.headmotion import gait_frequency_hz, headmotion_group
from pipelines.pole_metrics import pole_detection, pole_errors, pole_good, truth_at

APPROACH_M = (0.5, 2.5)
"""The approach: true depth within this range, m (the depth accuracy tests' range)."""

DEPTH_BINS_M = ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 2.5))
"""True-depth bins of the approach whose errors the row also reports, m."""

DEFAULT_SLOT_MS = 50.0
"""Pole slot used when neither the replay nor the recording stores ``pole.slot_ms``."""

TABLE_FORMATS = (".csv", ".json")
"""File name extensions :func:`write_table` writes."""

NAN = math.nan

_EVALUATED = (POLE, DEPTH, CONTROL)
"""The groups the row evaluates, read from the replay or from the recording's ``/online``."""


# --- plain-array metrics ------------------------------------------------------------------

def depth_errors(t, estimate, t_truth, depth_truth, *,
                 depth_range_m: tuple[float, float] | None = None) -> dict[str, float]:
    """Errors of one depth estimator against the true depth at each estimate's ``t``.

    Rows considered: those whose interpolated true depth is finite and positive (and, with
    ``depth_range_m = (lo, hi)``, ``lo <= depth <= hi``). An estimate is *defined* if finite.

    Returns
    -------
    dict
        ``n`` (rows considered), ``defined`` (fraction of them with an estimate),
        ``abs_err_median_m`` (median of ``|estimate − truth|`` over defined rows),
        ``rel_err_median`` (median of ``|estimate − truth| / truth``), ``bias_m`` (median
        of ``estimate − truth``).

    Examples
    --------
    >>> r = depth_errors([0, 1, 2, 3], [2.2, np.nan, 1.2, 0.45], [0, 3], [2.0, 0.5])
    >>> r["n"], r["defined"], round(r["abs_err_median_m"], 9), round(r["rel_err_median"], 9)
    (4, 0.75, 0.2, 0.1)
    >>> round(r["bias_m"], 9)
    0.2
    """
    q = np.asarray(t, np.int64)
    est = np.asarray(estimate, np.float64)
    truth = truth_at(t_truth, depth_truth, q)
    with np.errstate(invalid="ignore"):
        rows = np.isfinite(truth) & (truth > 0)
        if depth_range_m is not None:
            rows &= (truth >= depth_range_m[0]) & (truth <= depth_range_m[1])
    defined = rows & np.isfinite(est)
    n = int(rows.sum())
    signed = est[defined] - truth[defined]
    err = np.abs(signed)
    return {"n": n, "defined": float(defined.sum() / n) if n else NAN,
            "abs_err_median_m": float(np.median(err)) if err.size else NAN,
            "rel_err_median": float(np.median(err / truth[defined])) if err.size else NAN,
            "bias_m": float(np.median(signed)) if err.size else NAN}


def command_agreement(t_a, command_a, t_b, command_b) -> dict[str, Any]:
    """How far two command sequences (e.g. replayed and online) agree.

    Returns
    -------
    dict
        ``matched`` (rows whose ``t`` occurs in both), ``agreement`` (fraction of matched
        rows with equal commands; NaN if none match), ``identical`` (same length, same ``t``
        and same commands, row by row).

    Examples
    --------
    >>> command_agreement([1, 2, 3, 4], [0, 1, 1, -1], [2, 3, 4, 5], [1, 0, -1, 0])
    {'matched': 3, 'agreement': 0.6666666666666666, 'identical': False}
    """
    ta, tb = np.asarray(t_a, np.int64), np.asarray(t_b, np.int64)
    ca, cb = np.asarray(command_a), np.asarray(command_b)
    _, ia, ib = np.intersect1d(ta, tb, assume_unique=False, return_indices=True)
    matched = int(ia.size)
    identical = bool(ta.size == tb.size and np.array_equal(ta, tb) and np.array_equal(ca, cb))
    return {"matched": matched,
            "agreement": float(np.mean(ca[ia] == cb[ib])) if matched else NAN,
            "identical": identical}


def command_switches(command) -> int:
    """How often the command changes, counting from the robot's initial 0 (straight).

    Examples
    --------
    >>> command_switches([0, 0, 1, 1, -1, -1, 0]), command_switches([])
    (3, 0)
    """
    c = np.r_[0, np.asarray(command, np.int64)]
    return int(np.count_nonzero(c[1:] != c[:-1]))


def headmotion_metrics(frequency_hz: float, amplitude_m: float, t_us, reconstructed,
                       t_truth, lateral_truth, *, gait_frequency: float) -> dict[str, float]:
    """Head motion against the ground-truth lateral trajectory and the gait's frequency.

    ``lateral_truth`` (m, at ``t_truth``) is the measured lateral offset from the mean path;
    ``reconstructed`` (m, at ``t_us``) the analysis's model of it. The analysis was fitted to
    that same series, so the amplitude and RMS figures are fit residuals (how much of the
    swing the sinusoid misses), not errors against an independent truth; only the frequency
    is compared with an independent value, the gait's.

    Returns
    -------
    dict
        ``headmotion_frequency_rel_err`` ``(f − f_gait)/f_gait``;
        ``headmotion_amplitude_truth_m`` ``√2·RMS`` of the true lateral offset after
        removing its least-squares mean and linear drift (the amplitude of a sinusoid of the
        same power); ``headmotion_fit_residual_amplitude_rel`` ``A/A_truth − 1``;
        ``headmotion_fit_residual_rms_m`` RMS of ``reconstructed − truth`` at the common
        samples.

    Examples
    --------
    >>> t = np.arange(0, 10_000_000, 10_000)
    >>> y = 0.1 * np.sin(2 * np.pi * 0.32e-6 * t)               # 3.2 periods
    >>> r = headmotion_metrics(0.32, 0.1, t, y, t, y, gait_frequency=0.32)
    >>> r["headmotion_frequency_rel_err"], r["headmotion_fit_residual_rms_m"]
    (0.0, 0.0)
    >>> round(r["headmotion_amplitude_truth_m"], 2)
    0.1
    """
    tt = np.asarray(t_truth, np.int64)
    yt = np.asarray(lateral_truth, np.float64)
    if yt.size >= 3:
        tau = (tt - tt[0]) * 1e-6
        base = np.stack([np.ones_like(tau), tau], axis=1)
        coef, *_ = np.linalg.lstsq(base, yt, rcond=None)
        a_truth = float(math.sqrt(2.0) * np.sqrt(np.mean((yt - base @ coef) ** 2)))
    else:
        a_truth = NAN
    q = np.asarray(t_us, np.int64)
    common = np.isin(q, tt)
    if common.any():
        idx = np.searchsorted(tt, q[common])
        rms = float(np.sqrt(np.mean((np.asarray(reconstructed, np.float64)[common]
                                     - yt[idx]) ** 2)))
    else:
        rms = NAN
    f_err = (frequency_hz - gait_frequency) / gait_frequency if gait_frequency > 0 else NAN
    return {"headmotion_frequency_rel_err": float(f_err),
            "headmotion_amplitude_truth_m": a_truth,
            "headmotion_fit_residual_amplitude_rel": float(amplitude_m / a_truth - 1)
            if a_truth > 0 else NAN,
            "headmotion_fit_residual_rms_m": rms}


# --- one recording ------------------------------------------------------------------------

HEADMOTION_KEYS = ("headmotion_frequency_hz", "headmotion_amplitude_m", "headmotion_model_a",
                   "headmotion_model_b", "headmotion_frequency_rel_err",
                   "headmotion_amplitude_truth_m", "headmotion_fit_residual_amplitude_rel",
                   "headmotion_fit_residual_rms_m")
"""The head-motion columns of a row (NaN where the analysis is not available)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class _Inputs:
    """What one row is computed from: the recording's groups and the evaluated outputs."""

    truth: dict[str, np.ndarray]
    """``/ground_truth``."""
    rec_config: dict[str, Any]
    """The recording's ``config``."""
    attrs: dict[str, Any]
    """The recording's root attributes."""
    scene: str
    online: dict[str, dict[str, np.ndarray] | None]
    """``/online/{pole,depth,control}``."""
    calibration: dict[str, Any]
    """``/online/headmotion``'s attributes (the head-motion calibration)."""
    width: int
    evaluated: str
    """``replay`` or ``online``."""
    groups: dict[str, dict[str, np.ndarray] | None]
    """The evaluated ``pole``, ``depth``, ``control`` groups."""
    config: dict[str, Any]
    """The evaluated outputs' configuration."""
    made_by: Any
    """The evaluated file's ``detector`` attribute (JSON text, or None in older files)."""
    headmotion: tuple[str, dict[str, Any], tuple[np.ndarray, ...]] | EventkitError
    """:func:`_headmotion`: where the analysis comes from (``replay`` or ``computed``), its
    attributes and series, or why there is none."""


def _get(config: Mapping[str, Any], section: str, key: str, default=None):
    value = config.get(section, {})
    return value.get(key, default) if isinstance(value, Mapping) else default


def _read_replay(replay_path: Path, recording_path: Path):
    """The replay's evaluated groups, configuration and ``/headmotion`` (attrs, datasets)."""
    with ReplayFile(replay_path) as replay:
        # replay stores the input's name as printable() text (HDF5 strings are UTF-8)
        made_from = Path(replay.input).name
        if made_from and made_from != printable(recording_path.name):
            raise EventkitError(
                f"{replay_path}: is the replay of {made_from}, not of "
                f"{recording_path.name}; pass the matching pair")
        groups = {g: replay.columns(g) for g in _EVALUATED}
        try:
            config = replay.config
        except CorruptFileError:
            config = {}
        hm = None
        if HEADMOTION in replay:
            hm = (replay.group_attrs(HEADMOTION) or {}, replay.columns(HEADMOTION) or {})
        made_by = replay.attrs.get("detector")
    return groups, config, hm, made_by


def _headmotion(rec: Recording, stored):
    """The head-motion analysis the row reports: ``(source, attrs, (model_t, model_y,
    truth_t, truth_y))``, or the :class:`EventkitError` saying why there is none.

    The replay's ``/headmotion`` (``stored``: attrs, datasets) when it holds the analysis;
    it is computed from the recording's ground truth (:func:`headmotion_group`) only when
    the replay has none, or lacks one of its series (an older replay), which the computed
    analysis then fills in.
    """
    if stored is not None and "frequency_hz" in stored[0] and {
            "t", "measured", "lateral"} <= stored[1].keys():
        attrs, data = stored
        return "replay", attrs, (data["t"], data["lateral"], data["t"], data["measured"])
    try:
        c_attrs, c_data = headmotion_group(rec)
    except EventkitError as e:
        return e
    source, attrs, data = "computed", c_attrs, c_data
    if stored is not None and "frequency_hz" in stored[0]:
        source, attrs, data = "replay", *stored
    truth = ((data["t"], data["measured"]) if "measured" in data and "t" in data
             else (c_data["t"], c_data["measured"]))
    return source, attrs, (data.get("t", c_data["t"]), data.get("lateral", c_data["lateral"]),
                           *truth)


def _read_inputs(recording_path: Path, replay_path: Path | None) -> _Inputs:
    with Recording(recording_path) as rec:
        h5 = rec.h5
        if h5path(GROUND_TRUTH, "t") not in h5:
            raise EventkitError(
                f"{recording_path}: metrics need /ground_truth (a simulated recording from "
                f"eventkit record); this file has none (source={rec.meta.source!r})")
        online_rows = {g: group_columns(h5, online(g)) for g in _EVALUATED}
        rec_config = dict(rec.config)
        stored = None
        if replay_path is not None:
            groups, config, stored, made_by = _read_replay(replay_path, recording_path)
        else:
            groups, config = online_rows, rec_config
            made_by = plain(h5.attrs.get("detector"))
        calibration = h5.get(online(HEADMOTION))
        return _Inputs(
            truth=group_columns(h5, GROUND_TRUTH), rec_config=rec_config,
            attrs={k: plain(v) for k, v in h5.attrs.items()},
            scene=str(plain(h5[SCENE].attrs.get("name", ""))) if SCENE in h5 else "",
            online=online_rows,
            calibration=({k: plain(v) for k, v in calibration.attrs.items()}
                         if calibration is not None else {}),
            width=rec.width, evaluated="online" if replay_path is None else "replay",
            groups=groups, config=config, made_by=made_by,
            headmotion=_headmotion(rec, stored))


def _identity(inp: _Inputs, recording_path: Path, replay_path: Path | None) -> dict[str, Any]:
    """What the row is of: files, scene, seed, methods, outcome, run length."""
    outcome = str(inp.attrs.get("outcome", ""))
    t_gt = inp.truth["t"].astype(np.int64)
    dist = inp.truth.get("pole_distance", np.empty(0))
    return {
        "file": recording_path.name,
        "replay": replay_path.name if replay_path is not None else "",
        "evaluated": inp.evaluated,
        "scene": inp.scene,
        "seed": int(_get(inp.rec_config, "record", "seed", -1)),
        "detector": str(_get(inp.config, "perception", "detector", "")),
        "pole_method": str(_get(inp.config, "pole", "method", "")),
        "depth_method": str(_get(inp.config, "control", "depth", "")),
        "outcome": outcome,
        "reached": outcome == "reached",
        "t_end_s": float(t_gt[-1] / 1e6) if t_gt.size else NAN,
        "final_distance_m": float(dist[-1]) if dist.size else NAN,
    }


def _detector_columns(inp: _Inputs, spec: str) -> dict[str, Any]:
    """Who made the poles: the ``detector`` attribute the replay (or the closed loop) wrote,
    as columns; files without it name a built-in detector by its spec alone. A plugin
    answers poles itself, so no pole method ran (``pole_method`` is ``plugin``)."""
    try:
        found = json.loads(inp.made_by) if inp.made_by is not None else {}
    except (TypeError, ValueError):
        found = {}
    builtin = BUILT_IN.get(spec, ("", ""))
    out = {"detector_module": str(found.get("module", builtin[0])),
           "detector_class": str(found.get("name", builtin[1])),
           "detector_version": str(found.get("version", "")),
           "detector_params": json.dumps(found.get("params", {}), sort_keys=True)}
    if spec and spec not in BUILT_IN:
        out["pole_method"] = "plugin"
    return out


def _pole_row(inp: _Inputs) -> dict[str, Any]:
    """Pole detection against the true width and column (docs/metrics.md, "Pole")."""
    gt, width = inp.truth, inp.width
    t_gt = gt["t"].astype(np.int64)
    slot_ms = _get(inp.config, "pole", "slot_ms", None)
    if slot_ms is None:
        slot_ms = _get(inp.rec_config, "pole", "slot_ms", DEFAULT_SLOT_MS)
    slot_us = int(round(float(slot_ms) * 1000))
    poles = inp.groups.get(POLE)
    if poles is None:  # a replay that stopped at the snn stage
        poles = {"t": np.empty(0, np.int64), "width": np.empty(0), "offset": np.empty(0)}
    det = pole_detection(poles["t"], slot_us, t_gt, gt["pole_width_px"], gt["pole_offset_px"],
                         sensor_width=width)
    good = pole_good(poles["t"], poles["width"], poles["offset"], slot_us, t_gt,
                     gt["pole_width_px"], gt["pole_offset_px"], sensor_width=width)
    row: dict[str, Any] = {"pole_slot_ms": float(slot_ms)}
    row.update({f"pole_{k}": v for k, v in good.items()})
    row.update({f"pole_{k}": v for k, v in det.items()})
    if inp.groups.get(POLE) is None:
        row["pole_any_detection_rate"] = row["pole_good_rate"] = NAN
    row.update(pole_errors(poles["t"], poles["width"], poles["offset"], t_gt,
                           gt["pole_width_px"], gt["pole_offset_px"], sensor_width=width))
    return row


def _depth_row(inp: _Inputs) -> dict[str, Any]:
    """Both depth estimators against the true depth, overall, over the approach and per
    true-depth bin (docs/metrics.md, "Depth")."""
    depth, t_gt, truth = inp.groups.get(DEPTH), inp.truth["t"], inp.truth["pole_depth"]
    scopes = [("", None), ("_approach", APPROACH_M)] + [
        (f"_{lo:g}_{hi:g}m", (lo, hi)) for lo, hi in DEPTH_BINS_M]
    row: dict[str, Any] = {}
    for name, column in (("paper", "distance"), ("robust", "distance_robust")):
        for scope, rng in scopes:
            if depth is not None:
                r = depth_errors(depth["t"], depth[column], t_gt, truth, depth_range_m=rng)
            else:
                r = depth_errors([], [], t_gt, truth, depth_range_m=rng)
            keys = r if not scope[1:2].isdigit() else ("n", "rel_err_median")
            row.update({f"depth_{name}{scope}_{k}": r[k] for k in keys})
    return row


def _headmotion_row(inp: _Inputs) -> dict[str, Any]:
    """The head's swing against the gait and its own ground truth, and the calibration the
    recorder used (docs/metrics.md, "Head motion")."""
    f_gait = gait_frequency_hz(inp.rec_config)
    row: dict[str, Any] = {"gait_frequency_hz": f_gait, **dict.fromkeys(HEADMOTION_KEYS, NAN),
                           "headmotion_source": "", "headmotion_segment": ""}
    if isinstance(inp.headmotion, EventkitError):
        row["headmotion_source"] = f"error: {inp.headmotion}"
    else:
        source, attrs, (model_t, model_y, truth_t, truth_y) = inp.headmotion
        row.update({
            "headmotion_source": source,
            "headmotion_segment": str(attrs.get("segment", "")),
            "headmotion_frequency_hz": float(attrs["frequency_hz"]),
            "headmotion_amplitude_m": float(attrs["amplitude_m"]),
            "headmotion_model_a": float(attrs.get("model_a", NAN)),
            "headmotion_model_b": float(attrs.get("model_b", NAN)),
        })
        row.update(headmotion_metrics(row["headmotion_frequency_hz"],
                                      row["headmotion_amplitude_m"], model_t, model_y,
                                      truth_t, truth_y,
                                      gait_frequency=f_gait if f_gait > 0 else NAN))
    row["calibration_frequency_hz"] = float(inp.calibration.get("frequency_hz", NAN))
    row["calibration_amplitude_m"] = float(inp.calibration.get("amplitude_m", NAN))
    return row


def _control_row(inp: _Inputs) -> dict[str, Any]:
    """The decisions: how many, how often they switch, and (replay) agreement with the
    online ones (docs/metrics.md, "Control")."""
    mine, theirs = inp.groups.get(CONTROL), inp.online.get(CONTROL)
    row: dict[str, Any] = {
        "control_n": int(mine["t"].size) if mine is not None else 0,
        "control_n_online": int(theirs["t"].size) if theirs is not None else 0,
    }
    if inp.evaluated == "replay" and mine is not None and theirs is not None:
        agree = command_agreement(mine["t"], mine["command"], theirs["t"], theirs["command"])
    else:
        agree = {"matched": 0, "agreement": NAN, "identical": False}
    row.update({f"control_{k}": v for k, v in agree.items()})
    row["control_switches"] = command_switches(mine["command"]) if mine is not None else 0
    return row


def recording_metrics(recording_path: str | os.PathLike,
                      replay_path: str | os.PathLike | None) -> dict[str, Any]:
    """All metrics of one recording and its replay, as one flat row.

    Parameters
    ----------
    recording_path : path-like
        A simulated recording (``eventkit record``), with ``/ground_truth``.
    replay_path : path-like or None
        Its ``eventkit replay`` output (``--stage control`` for every metric; a shorter
        stage leaves the later metrics NaN). ``None``: evaluate the ``/online`` groups the
        closed loop wrote instead (``evaluated = "online"``; command agreement is then NaN).

    Returns
    -------
    dict
        ``{name: float | int | bool | str}``, every key always present; see docs/metrics.md.
        One stage at a time: what the row is of, pole, depth, head motion (the replay's
        ``/headmotion`` group when it holds the analysis, else computed from the
        recording's ground truth), control.

    Raises
    ------
    EventkitError
        The recording has no ``/ground_truth`` (an imported real recording), a file is
        not readable, or the replay's ``input`` attribute names another file.
    """
    recording_path = Path(recording_path)
    replay_path = None if replay_path is None else Path(replay_path)
    inp = _read_inputs(recording_path, replay_path)
    row = _identity(inp, recording_path, replay_path)
    row |= _detector_columns(inp, row["detector"])
    for stage in (_pole_row, _depth_row, _headmotion_row, _control_row):
        row |= stage(inp)
    return _lead(row, LEADING)


LEADING = ("file", "pole_good_rate", "pole_good_near_rate", "reached", "control_switches")
"""Columns that open the row: what a reader looks at first."""


def _lead(row: dict[str, Any], first: Iterable[str]) -> dict[str, Any]:
    head = {k: row[k] for k in first if k in row}
    return head | {k: v for k, v in row.items() if k not in head}


# --- tables -------------------------------------------------------------------------------

def metrics_table(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """Rows of :func:`recording_metrics` as a DataFrame, one row per recording, ``file``
    first; columns are the union of the rows' keys in first-seen order.

    Examples
    --------
    >>> metrics_table([{"a": 1, "file": "x.h5"}, {"file": "y.h5", "b": 2.0}]).columns.tolist()
    ['file', 'a', 'b']
    """
    rows = [dict(r) for r in rows]
    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    if "file" in columns:
        columns.remove("file")
        columns.insert(0, "file")
    return pd.DataFrame(rows, columns=columns)


def _json_value(value: Any) -> Any:
    value = plain(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_table(df: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write a metrics table as CSV or JSON (records), by the file name's extension.

    The file is written under ``<path>.partial`` and renamed, so no half-written table ever
    carries the final name. CSV: a header row, no index, NaN as an empty field. JSON: a
    list of ``{column: value}`` objects, floats written exactly (Python's shortest
    round-trip ``repr``), NaN as ``null``.

    Raises
    ------
    EventkitError
        An extension other than ``.csv`` or ``.json``, or a folder that does not exist.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in TABLE_FORMATS:
        raise EventkitError(f"{path}: unknown table format {path.suffix or '(none)'!r}; "
                            f"name the file .csv or .json")
    if not path.parent.is_dir():
        raise EventkitError(f"{path}: folder {path.parent} does not exist; create it first")
    with written_atomically(path) as tmp:
        if ext == ".csv":
            df.to_csv(tmp, index=False)
        else:
            records = [{k: _json_value(v) for k, v in r.items()}
                       for r in df.to_dict(orient="records")]
            tmp.write_text(json.dumps(records, indent=1, allow_nan=False) + "\n")
    return path
