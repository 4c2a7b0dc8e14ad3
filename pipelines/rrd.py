"""Rerun logging: a recording and its replay as one ``.rrd`` file, and the viewer.

:func:`write_rrd` reads a recording (or any importable event file) in time slots and the
replay's groups, and logs on one timeline of simulated time (``sim_time``): per slot the
event image with the detected lines and pole drawn on it, the spiking Hough network's
potential map, and as series the pole's width, column, depth and the steering commands,
against the ground truth where the recording has it; in 3D the snake's body, the head's
trajectory and the pole. :func:`view` opens the file in the rerun viewer. See docs/rerun.md.

The code is split as rerun's own examples are: reading (plain arrays: ``read_*``,
:func:`iter_slots`, :class:`SpikeStream`; :mod:`pipelines.rrd_read`), computing (images and
line segments: pure functions; :mod:`pipelines.rrd_images`) and logging (``log_*``, given a
:class:`rerun.RecordingStream`; here); :func:`write_rrd` wires them, and this module
re-exports the other two's names. Every entity path is in :data:`ENTITY`, the timeline's
name in :data:`TIMELINE`; time is set only through ``rec.set_time`` and ``rr.TimeColumn``.

Examples
--------
>>> ENTITY.event_image, TIMELINE
('events/image', 'sim_time')
>>> clip_lines([90], [10], 128, 128).round(1).tolist()  # the vertical line x = 10
[[[10.5, 128.0], [10.5, 0.0]]]
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from eventkit.errors import EventkitError, OutputExistsError
from eventkit.io.publish import written_atomically
from eventkit.io.schema import SNN
from eventkit.perception.snn import HoughSNN
from eventkit.scene.model import Pole, Scene
from pipelines.rrd_images import (
    OFF_RGB,
    ON_RGB,
    _clip,
    clip_lines,
    event_image,
    pole_lines,
    potential_image,
    slot_lines,
)
from pipelines.rrd_read import (
    ReplayTables,
    SpikeStream,
    WorldTables,
    iter_slots,
    read_replay,
    read_world,
)

__all__ = [
    "ENTITY", "TIMELINE", "Entities", "ReplayTables", "WorldTables", "read_replay",
    "read_world", "iter_slots", "SpikeStream", "event_image", "clip_lines", "slot_lines",
    "pole_lines", "potential_image", "write_rrd", "view", "viewer_command",
]


# --- names ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Entities:
    """Every rerun entity path :func:`write_rrd` logs to (docs/rerun.md says what is where)."""

    event_image: str = "events/image"
    """(H, W, 3) uint8 event image of the slot: ON green, OFF red (majority per pixel)."""
    event_lines: str = "events/lines"
    """LineStrips2D: the lines the detector found in the slot, coloured by polarity."""
    event_pole: str = "events/pole"
    """LineStrips2D: the detected pole's two edges and its centre line."""
    snn_potential: str = "snn/potential"
    """(180, 180, 3) uint8: the network's potentials at the slot's end (rows θ, columns ρ−1)."""
    snn_spikes: str = "snn/spikes"
    """Points2D: the slot's output spikes on the potential map."""
    width: str = "plots/width/detected"
    """Scalars: detected pole width, px."""
    width_truth: str = "plots/width/truth"
    """Scalars: ground-truth projected width at the reference row, px."""
    column: str = "plots/column/detected"
    """Scalars: detected centre column ``l`` at the reference row, px."""
    column_truth: str = "plots/column/truth"
    """Scalars: ground-truth centre column at the reference row, px."""
    depth_paper: str = "plots/depth/paper"
    """Scalars: depth by the paper's Eq. 4, m (undefined values left out)."""
    depth_robust: str = "plots/depth/robust"
    """Scalars: depth by the robust estimator, m."""
    depth_truth: str = "plots/depth/truth"
    """Scalars: ground-truth depth of the pole's axis along the optical axis, m."""
    command: str = "plots/command/replay"
    """Scalars: the replayed steering command (−1 left, 0 straight, +1 right)."""
    command_online: str = "plots/command/online"
    """Scalars: the command the closed loop decided while recording."""
    world: str = "world"
    """World frame (z up, metres)."""
    head_trajectory: str = "world/head_trajectory"
    """LineStrips3D (static): the DVS optical centre's whole path."""
    body: str = "world/body"
    """LineStrips3D + Points3D: head and the 15 modules at the slot's end."""
    pole: str = "world/pole"
    """Cylinders3D: the target pole (static; a moving pole's centre on the timeline)."""
    lookalikes: str = "world/lookalikes"
    """Cylinders3D, one child per look-alike pole (as :attr:`pole`)."""
    distractors: str = "world/distractors"
    """Boxes3D / Cylinders3D (static): the scene's other objects."""

    def paths(self) -> tuple[str, ...]:
        """All entity paths, in field order."""
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self))


ENTITY = Entities()
"""The entity paths; change them here only."""

TIMELINE = "sim_time"
"""The timeline: seconds since the recording's start (``t / 1e6``; for an imported file,
since its first event), as a rerun duration."""

_LINE_RGBA = {1: (140, 255, 140, 150), -1: (255, 140, 140, 150)}
_POLE_RGB = (255, 215, 0)
_LOOKALIKE_RGB = (150, 150, 150)
_DETECTED_RGB = (255, 150, 0)
_TRUTH_RGB = (200, 200, 200)
_ROBUST_RGB = (0, 190, 255)
_ONLINE_RGB = (190, 120, 255)
_BODY_RGB = (80, 160, 255)
_HEAD_RGB = (255, 80, 80)
_MODULE_RADIUS_M = 0.025
"""Module capsule radius (docs/simulator.md), for the body's points."""


def _finite(t_us: np.ndarray, values: np.ndarray, t_limit: int | None,
            clip: tuple[float, float] | None = None):
    """Seconds and values where the value is finite (and ``t <= t_limit``), values held
    inside ``clip`` (an estimate of 1,000 m would flatten the truth's curve to a line)."""
    values = np.asarray(values, np.float64)
    keep = np.isfinite(values)
    if t_limit is not None:
        keep &= t_us <= t_limit
    values = values[keep]
    if clip is not None:
        values = np.clip(values, *clip)
    return t_us[keep] / 1e6, values


DEPTH_CLIP_FACTOR = 1.5
"""Depth estimates are plotted within 0 … this × the largest true depth (as Figure 7's
axis), so that the truth's curve stays readable."""

SHOWN_LINES = 4
"""Lines drawn per polarity and slot from ``/lines``, strongest first (and the pole's
edges, whatever their rank): more cannot be told apart at near range."""


def _series(replay: ReplayTables, world: WorldTables,
            t_limit: int | None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every scalar series to plot: ``{entity: (seconds, values)}`` (missing ones left out)."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if replay.pole is not None:
        out[ENTITY.width] = _finite(replay.pole["t"], replay.pole["width"], t_limit)
        out[ENTITY.column] = _finite(replay.pole["t"], replay.pole["offset"], t_limit)
    truth = world.truth or {}
    if replay.depth is not None:
        deepest = np.nanmax(truth["pole_depth"]) if len(truth.get("pole_depth", ())) else None
        clip = None if deepest is None else (0.0, DEPTH_CLIP_FACTOR * float(deepest))
        out[ENTITY.depth_paper] = _finite(replay.depth["t"], replay.depth["distance"], t_limit,
                                          clip)
        out[ENTITY.depth_robust] = _finite(replay.depth["t"], replay.depth["distance_robust"],
                                           t_limit, clip)
    if replay.control is not None:
        out[ENTITY.command] = _finite(replay.control["t"], replay.control["command"], t_limit)
    if world.online_control is not None:
        oc = world.online_control
        out[ENTITY.command_online] = _finite(oc["t"], oc["command"], t_limit)
    for entity, key in ((ENTITY.width_truth, "pole_width_px"),
                        (ENTITY.column_truth, "pole_offset_px"),
                        (ENTITY.depth_truth, "pole_depth")):
        if key in truth:
            out[entity] = _finite(truth["t"], truth[key], t_limit)
    return {k: v for k, v in out.items() if len(v[0])}


def _series_styles() -> dict[str, rr.SeriesLines]:
    return {
        ENTITY.width: rr.SeriesLines(names="detected", colors=_DETECTED_RGB),
        ENTITY.width_truth: rr.SeriesLines(names="truth", colors=_TRUTH_RGB),
        ENTITY.column: rr.SeriesLines(names="detected", colors=_DETECTED_RGB),
        ENTITY.column_truth: rr.SeriesLines(names="truth", colors=_TRUTH_RGB),
        ENTITY.depth_paper: rr.SeriesLines(names="paper (Eq. 4)", colors=_DETECTED_RGB),
        ENTITY.depth_robust: rr.SeriesLines(names="robust", colors=_ROBUST_RGB),
        ENTITY.depth_truth: rr.SeriesLines(names="truth", colors=_TRUTH_RGB),
        ENTITY.command: rr.SeriesLines(names="replay", colors=_DETECTED_RGB,
                                       interpolation_mode="StepAfter"),
        ENTITY.command_online: rr.SeriesLines(names="online", colors=_ONLINE_RGB,
                                              interpolation_mode="StepAfter"),
    }


def _body_index(truth_t: np.ndarray, t_us: int) -> int:
    """Index of the last ground-truth sample at or before ``t_us`` (the first if none)."""
    return max(int(np.searchsorted(truth_t, t_us, side="right")) - 1, 0)


# --- logging -------------------------------------------------------------------------------

def blueprint(*, world: bool, series: set[str]) -> rrb.Blueprint:
    """The default layout: event image and potential map, the plots, the 3D world."""
    plots = [rrb.TimeSeriesView(origin=origin, name=name)
             for origin, name in (("plots/width", "pole width (px)"),
                                  ("plots/column", "pole column l (px)"),
                                  ("plots/depth", "depth (m)"),
                                  ("plots/command", "command (−1 left, +1 right)"))
             if any(s.startswith(origin + "/") for s in series)]
    images = rrb.Vertical(
        rrb.Spatial2DView(origin=ENTITY.event_image.split("/")[0], name="events, lines, pole"),
        rrb.Spatial2DView(origin=ENTITY.snn_potential.split("/")[0],
                          name="SNN potential (rows θ, columns ρ)"),
    )
    parts: list = [images]
    if plots:
        parts.append(rrb.Vertical(*plots))
    if world:
        parts.append(rrb.Spatial3DView(origin=ENTITY.world, name="world"))
    return rrb.Blueprint(rrb.Horizontal(*parts), rrb.TimePanel(timeline=TIMELINE),
                         collapse_panels=False)


def log_static(rec: rr.RecordingStream, world: WorldTables, series: set[str]) -> None:
    """Styles of the ``series`` present; the world frame, pole, distractors, head's path."""
    for entity, style in _series_styles().items():
        if entity in series:
            rec.log(entity, style, static=True)
    if world.truth is None and world.scene is None:
        return
    rec.log(ENTITY.world, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    scene = world.scene or {}
    truth = world.truth or {}
    pole, lookalikes = _scene_poles(scene)
    if pole is not None:
        _log_pole(rec, ENTITY.pole, pole, "pole", _POLE_RGB, truth.get("t"))
    for i, p in enumerate(lookalikes):
        _log_pole(rec, f"{ENTITY.lookalikes}/{i}", p, f"look-alike {i}", _LOOKALIKE_RGB,
                  truth.get("t"))
    boxes = [d for d in scene.get("distractors", ()) if d.get("kind") == "box"]
    cylinders = [d for d in scene.get("distractors", ()) if d.get("kind") == "cylinder"]
    if boxes:
        rec.log(ENTITY.distractors + "/boxes", rr.Boxes3D(
            centers=[[d["x"], d["y"], d["size"][2]] for d in boxes],
            half_sizes=[d["size"] for d in boxes],
            rotation_axis_angles=[rr.RotationAxisAngle(axis=(0, 0, 1),
                                                       degrees=d.get("yaw_deg", 0.0))
                                  for d in boxes],
            colors=[[int(255 * c) for c in d.get("rgb", (0.5, 0.5, 0.5))] for d in boxes],
            fill_mode="solid"), static=True)
    if cylinders:
        rec.log(ENTITY.distractors + "/cylinders", rr.Cylinders3D(
            lengths=[2 * d["size"][2] for d in cylinders],
            radii=[d["size"][0] for d in cylinders],
            centers=[[d["x"], d["y"], d["size"][2]] for d in cylinders],
            colors=[[int(255 * c) for c in d.get("rgb", (0.5, 0.5, 0.5))] for d in cylinders]),
            static=True)
    if "camera_pos" in truth and len(truth["camera_pos"]):
        rec.log(ENTITY.head_trajectory, rr.LineStrips3D([truth["camera_pos"]],
                                                        colors=[_HEAD_RGB], radii=[0.004]),
                static=True)


def _scene_poles(scene: dict) -> tuple[Pole | None, tuple[Pole, ...]]:
    """The target and look-alike poles of a ``/scene`` dict (None, () if it has none)."""
    try:
        parsed = Scene.from_dict(scene)
    except (ValueError, TypeError):  # no scene, or one this version cannot read
        pole = scene.get("pole")
        try:
            return Pole(x=float(pole["x"]), y=float(pole["y"]),
                        height=float(pole.get("height", 2.4)),
                        radius=float(pole.get("radius", 0.05))), ()
        except (ValueError, TypeError, KeyError, AttributeError):
            return None, ()
    return parsed.pole, parsed.lookalikes


MAX_POLE_ROWS = 2000
"""A moving pole's centre is logged at most this many times (ground-truth times, thinned)."""


def _log_pole(rec: rr.RecordingStream, entity: str, pole: Pole, label: str, rgb,
              truth_t: np.ndarray | None) -> None:
    """A pole as a cylinder: static where it stands still, else its centre on the timeline
    at the ground truth's times (:meth:`eventkit.scene.model.Pole.at`)."""
    h, r = float(pole.height), float(pole.radius)
    if not pole.moving or truth_t is None or not len(truth_t):
        rec.log(entity, rr.Cylinders3D(lengths=[h], radii=[r],
                                       centers=[[pole.x, pole.y, h / 2]], colors=[rgb],
                                       labels=[label]), static=True)
        return
    rec.log(entity, rr.Cylinders3D.from_fields(lengths=[h], radii=[r], colors=[rgb],
                                               labels=[label]), static=True)
    t_s = np.asarray(truth_t, np.float64)[::max(1, -(-len(truth_t) // MAX_POLE_ROWS))] / 1e6
    vx, vy = pole.velocity_mps
    centers = np.stack([pole.x + vx * t_s, pole.y + vy * t_s, np.full_like(t_s, h / 2)], 1)
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t_s)],
                     columns=rr.Cylinders3D.columns(centers=centers))


def log_series(rec: rr.RecordingStream, series: dict[str, tuple[np.ndarray, np.ndarray]]):
    """Each scalar series in one :meth:`~rerun.RecordingStream.send_columns` call."""
    for entity, (seconds, values) in series.items():
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=seconds)],
                         columns=rr.Scalars.columns(scalars=values))


def log_slot(rec: rr.RecordingStream, t_us: int, *, image: np.ndarray,
             lines: np.ndarray | None, line_polarity: np.ndarray, pole: np.ndarray | None,
             potential: np.ndarray | None, spikes_rc: np.ndarray | None,
             spikes_polarity: np.ndarray, body: np.ndarray | None) -> None:
    """Log one slot at ``t_us`` (its end): image, lines, pole, potentials, spikes, body.

    ``lines``/``pole``: (M, 2, 2) segments from :func:`clip_lines`/:func:`pole_lines`;
    ``spikes_rc``: (S, 2) points ``(ρ − 1, θ)`` on the potential map; ``body``: (16, 3).
    None: the input has no such data, nothing is logged. An empty array clears the entity,
    so that the viewer never shows the lines or pole of an earlier slot.
    """
    rec.set_time(TIMELINE, duration=t_us / 1e6)
    rec.log(ENTITY.event_image, rr.Image(image))
    if lines is not None:
        if len(lines):
            colors = np.array([_LINE_RGBA[1 if p > 0 else -1] for p in line_polarity], np.uint8)
            rec.log(ENTITY.event_lines, rr.LineStrips2D(lines, colors=colors, radii=0.25,
                                                        draw_order=20.0))
        else:
            rec.log(ENTITY.event_lines, rr.Clear(recursive=False))
    if pole is not None:
        if len(pole):
            rec.log(ENTITY.event_pole, rr.LineStrips2D(pole, colors=[_POLE_RGB], radii=0.6,
                                                       draw_order=30.0))
        else:
            rec.log(ENTITY.event_pole, rr.Clear(recursive=False))
    if potential is not None:
        rec.log(ENTITY.snn_potential, rr.Image(potential))
    if spikes_rc is not None:
        if len(spikes_rc):
            colors = np.where(spikes_polarity[:, None] > 0, np.array(ON_RGB)[None],
                              np.array(OFF_RGB)[None]).astype(np.uint8)
            rec.log(ENTITY.snn_spikes, rr.Points2D(spikes_rc + 0.5, colors=colors, radii=1.5,
                                                   draw_order=20.0))
        else:
            rec.log(ENTITY.snn_spikes, rr.Clear(recursive=False))
    if body is not None:
        colors = np.tile(np.array(_BODY_RGB, np.uint8), (len(body), 1))
        colors[0] = _HEAD_RGB
        rec.log(ENTITY.body, rr.LineStrips3D([body], colors=[_BODY_RGB], radii=[0.008]),
                rr.Points3D(body, colors=colors, radii=_MODULE_RADIUS_M))


def _shown_lines(rows: np.ndarray | None, t0: int, t1: int) -> np.ndarray | None:
    """``(theta, rho, polarity)`` of the slot's ``/lines`` worth drawing: the
    :data:`SHOWN_LINES` strongest of each polarity and the pole's edges; None without
    ``/lines``."""
    if rows is None:
        return None
    slot = rows[(rows["t"] > t0) & (rows["t"] <= t1)]
    slot = slot[(slot["rank"] < SHOWN_LINES) | (slot["pole"] == 1)]
    return np.stack([slot["theta"], slot["rho"], slot["polarity"]], axis=1).astype(np.float64)


# --- the writer ----------------------------------------------------------------------------

def _check_rrd_path(rrd_path: Path, force: bool) -> None:
    if rrd_path.suffix != ".rrd":
        raise EventkitError(f"{rrd_path}: a rerun file name must end in .rrd")
    if rrd_path.is_dir():
        raise OutputExistsError(f"{rrd_path}: is a directory; give a file name ending in .rrd")
    if rrd_path.exists() and not force:
        raise OutputExistsError(f"{rrd_path}: exists; pass --force to overwrite it")
    folder = rrd_path.parent
    if not folder.is_dir():
        raise EventkitError(f"{rrd_path}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise EventkitError(f"{rrd_path}: folder {folder} is not writable")


def write_rrd(recording_path: str | os.PathLike, replay_path: str | os.PathLike,
              rrd_path: str | os.PathLike, *, slot_ms: float | None = None,
              max_slots: int | None = None, force: bool = False) -> Path:
    """Write a recording and its replay as a rerun ``.rrd`` file (see docs/rerun.md).

    Parameters
    ----------
    recording_path : path-like
        The eventkit recording the replay was made from, or the importable file it was
        replayed from directly (an ``.aedat``, ``.raw``, ...; then there is no ground truth).
    replay_path : path-like
        Its ``eventkit replay`` output; groups it lacks (``/depth``, ``/control``) are not
        logged.
    rrd_path : path-like
        Output file, ending in ``.rrd``; written as ``<rrd_path>.partial`` and renamed at
        the end, so no half-written file carries the final name.
    slot_ms : float, optional
        Length of a slot, ms: one event image, line set, pole and potential map per slot.
        Default: the replay's pole slot (``pole.slot_ms``, 50 ms), so that each slot shows
        the pole detected from exactly its spikes.
    max_slots : int, optional
        Log only the first ``max_slots`` slots (series are cut at the same time).
    force : bool
        Overwrite an existing ``rrd_path``.

    Returns
    -------
    Path
        ``rrd_path``.

    Raises
    ------
    EventkitError
        A missing or unreadable input, a replay of another sensor size, a bad output path;
        nothing is left under the output name or the temporary one.

    Notes
    -----
    Each slot ``[t0, t1)`` is logged at ``sim_time = t1`` (s): the pole detector's output
    time. The potential map is the network re-run over the events (with the replay's SNN
    configuration) and read at ``t1``; its spikes equal the replay's ``/snn``.
    """
    rrd_path = Path(rrd_path)
    recording_path = Path(recording_path)
    _check_rrd_path(rrd_path, force)
    replay = read_replay(replay_path)
    world = read_world(recording_path)
    slot_ms = replay.slot_ms if slot_ms is None else slot_ms
    slot_us = int(round(float(slot_ms) * 1000))
    if slot_us < 1:
        raise EventkitError(f"slot_ms={slot_ms!r}: must be at least 0.001 ms")
    if max_slots is not None and (isinstance(max_slots, bool) or int(max_slots) < 1):
        raise EventkitError(f"max_slots={max_slots!r}: must be a positive integer")
    t_limit = None if max_slots is None else int(max_slots) * slot_us
    series = _series(replay, world, t_limit)

    rec = rr.RecordingStream("eventkit", send_properties=True)
    rec.set_log_time_enabled(False)  # wall-clock logging time means nothing here: one timeline
    rec.set_log_tick_enabled(False)
    with written_atomically(rrd_path) as tmp:
        rec.save(tmp, default_blueprint=blueprint(world=world.truth is not None,
                                                  series=set(series)))
        try:
            rec.send_recording_name(recording_path.name)
            log_static(rec, world, set(series))
            log_series(rec, series)
            _log_slots(rec, recording_path, replay, world, slot_us, max_slots)
            rec.flush()
        finally:
            rec.disconnect()  # the stream lets go of the file before it is renamed or deleted
    return rrd_path


def _log_slots(rec, recording_path, replay: ReplayTables, world: WorldTables,
               slot_us: int, max_slots: int | None) -> None:
    """Read, compute and log slot by slot (memory: one slot of events and of spikes)."""
    width, height = replay.width, replay.height
    snn = HoughSNN(replay.snn, width=width, height=height)
    spikes = SpikeStream(replay.path, replay.line_group) if replay.line_group else None
    truth = world.truth or {}
    body_t = truth["t"] if len(truth.get("body_pos", ())) else None
    poles = replay.pole
    no_spikes = np.empty(0, [("t", "<i8"), ("theta", "<i2"), ("rho", "<i2"),
                             ("polarity", "i1")])
    warned = False
    try:
        for t0, t1, events in iter_slots(recording_path, slot_us, max_slots=max_slots,
                                         width=width, height=height):
            own = snn.process(events)
            slot_spikes = spikes.until(t1) if spikes is not None else no_spikes
            if replay.line_group == SNN and len(own) != len(slot_spikes) and not warned:
                warnings.warn(
                    f"{replay.path}: /snn has {len(slot_spikes)} spikes in the slot ending at "
                    f"{t1} us, the network re-run for the potential map {len(own)}; the replay "
                    "was not made from this recording (or with another SNN configuration)",
                    stacklevel=3)
                warned = True
            keys = _shown_lines(replay.lines, t0, t1)
            if keys is None:  # no /lines: each spike's line
                keys, _ = slot_lines(slot_spikes)
            lines, kept = _clip(keys[:, 0], keys[:, 1], width, height)
            pole = None
            if poles is not None:
                pole = np.empty((0, 2, 2))
                hit = np.flatnonzero((poles["t"] > t0) & (poles["t"] <= t1))
                if len(hit):
                    p = poles[hit[-1]]
                    pole = pole_lines(float(p["theta"]), float(p["width"]),
                                      float(p["offset"]), replay.pole_row, width, height)
            on_map = None
            if replay.line_group == SNN:
                on_map = np.stack([slot_spikes["rho"] - 1.0, slot_spikes["theta"] * 1.0], axis=1)
            log_slot(
                rec, t1, image=event_image(events, width, height),
                lines=lines if spikes is not None else None, line_polarity=keys[kept, 2],
                pole=pole, potential=potential_image(snn.potentials(t1), replay.snn.threshold),
                spikes_rc=on_map, spikes_polarity=slot_spikes["polarity"],
                body=truth["body_pos"][_body_index(body_t, t1)] if body_t is not None else None,
            )
    finally:
        if spikes is not None:
            spikes.close()


# --- the viewer ----------------------------------------------------------------------------

_DISPLAY_VARS = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")


def viewer_command(rrd_path: str | os.PathLike, *, web: bool = False) -> list[str]:
    """The command line that opens ``rrd_path`` in the rerun viewer.

    The ``rerun`` executable that rerun-sdk installs beside the interpreter, else one on
    ``PATH``, else ``python -m rerun``. ``web``: serve the web viewer over HTTP
    (``--web-viewer``) instead of opening a native window.
    """
    exe = Path(sys.executable).with_name("rerun.exe" if os.name == "nt" else "rerun")
    if exe.is_file():
        cmd = [str(exe)]
    elif shutil.which("rerun"):
        cmd = [shutil.which("rerun")]
    else:
        cmd = [sys.executable, "-m", "rerun"]
    return [*cmd, *(["--web-viewer"] if web else []), str(rrd_path)]


def _no_display() -> bool:
    """True on Linux/BSD without an X11 or Wayland display (macOS and Windows always have one)."""
    if sys.platform == "darwin" or os.name == "nt":
        return False
    return not any(os.environ.get(k) for k in _DISPLAY_VARS)


def view(rrd_path: str | os.PathLike, *, web: bool = False) -> None:
    """Open an ``.rrd`` file in the rerun viewer and wait until it is closed.

    Parameters
    ----------
    rrd_path : path-like
        A file written by :func:`write_rrd`.
    web : bool
        Serve the web viewer over HTTP (``rerun --web-viewer``; the address is printed) and
        open no window: works on a machine without a display. Stop it with Ctrl-C.

    Raises
    ------
    EventkitError
        The file does not exist; no display is available for the native viewer (Linux with
        neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set); the viewer cannot be started or
        exits with an error (its last message is quoted). The viewer's own messages are
        passed through to stderr.
    """
    path = Path(rrd_path)
    if not path.is_file():
        raise EventkitError(f"{path}: no such file; write it first with write_rrd")
    if not web and _no_display():
        raise EventkitError(
            f"{path}: cannot open the rerun viewer: no display (neither DISPLAY nor "
            f"WAYLAND_DISPLAY is set); view it with the web viewer (rerun --web-viewer "
            f"{path}) or copy it to a machine with a display and run `rerun {path.name}`")
    cmd = viewer_command(path, web=web)
    try:
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, errors="replace")
    except OSError as e:
        raise EventkitError(f"{path}: cannot start the rerun viewer ({cmd[0]}): {e}; "
                            "install it with pip install 'rerun-sdk==0.41.*'") from e
    last = ""
    try:
        for line in proc.stderr:
            sys.stderr.write(line)
            last = line.strip() or last
        rc = proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        proc.wait()
        return
    if rc != 0:
        raise EventkitError(f"{path}: the rerun viewer exited with status {rc}: {last}")
