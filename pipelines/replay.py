"""Batch replay: run recordings through the perception stages, write ``<name>.replay.h5``.

The stage objects are the very ones the online loop uses (:mod:`eventkit.perception.snn`,
:mod:`eventkit.perception.pole.detector`, ...); replay is a loop over event windows feeding them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eventkit.camera import DVS128, Camera
from eventkit.config import apply_overrides, from_jsonable
from eventkit.errors import ConfigError, EventkitError
from eventkit.io.importers import detect_format, open_source
from eventkit.io.recording import Recording
from eventkit.io.replayfile import ReplayWriter
from eventkit.io.schema import GROUND_TRUTH, HEADMOTION, ROBOT, h5path
from eventkit.perception.chain import GROUP_DTYPES, Perception, default_configs
from eventkit.perception.stage import REPLAY_STAGES
from pipelines.replay_windows import Read, detected, window_reads


@dataclass(frozen=True, kw_only=True)
class ReplayConfig:
    """How replay feeds the stages."""

    window_ms: float = 50.0
    """Events are read and fed in windows of this length, ms (memory holds one window)."""

    def __post_init__(self) -> None:
        if not self.window_ms * 1000 >= 1:
            raise ConfigError(f"replay.window_ms={self.window_ms!r}: must be >= 0.001 ms")


@dataclass(frozen=True)
class ReplayResult:
    """What one replay produced."""

    input: Path
    output: Path
    events: int
    rows: dict[str, int]
    seconds: float
    duration_s: float


class EventInput:
    """Event windows of a recording or of any importable file, times relative to its start.

    An importable file is read as :func:`eventkit.io.convert.convert` would store it
    (``t_offset`` = the first event's time), so replaying it directly or after conversion
    gives the same result.
    """

    def __init__(self, path: str | os.PathLike, *, width: int | None = None,
                 height: int | None = None):
        self.path = Path(path)
        self.format = detect_format(self.path)
        self.stored_config: dict = {}
        self._head = (np.empty(0, np.int64), np.empty(0, np.float64))
        if self.format == "eventkit":
            self._rec = Recording(self.path)
            self.width, self.height = self._rec.width, self._rec.height
            fov_deg = self._rec.meta.fov_deg
            self.n_events: int | None = len(self._rec)
            self.stored_config = dict(self._rec.config)
            h5 = self._rec.h5
            t, angle = h5path(ROBOT, "t"), h5path(ROBOT, "head_angle")
            if t in h5 and angle in h5:  # what the robot measured
                self._head = (h5[t][()], h5[angle][()])
        else:
            self._rec = None
            self._src = open_source(self.path, self.format, width=width, height=height)
            self.width, self.height = self._src.width, self._src.height
            fov_deg = DVS128.fov_deg  # foreign files name no lens: the DVS128's 65°
            self.n_events = None
        self.camera = Camera(width=self.width, height=self.height, fov_deg=fov_deg)

    def windows(self, window_us: int) -> Iterator[tuple[np.ndarray, int]]:
        """Yield ``(events, until)``: the stream is complete before ``until`` µs."""
        for events, windows in self.reads(window_us):
            for until, a, b in windows:
                yield events[a:b], until

    def reads(self, window_us: int) -> Iterator[Read]:
        """The windows of :meth:`windows` as they are read (a recording's many at a time,
        :func:`pipelines.replay_windows.window_reads`)."""
        if self._rec is not None:
            yield from window_reads(self._rec, window_us)
            return
        t_offset = None
        for chunk in self._src.chunks():
            if not len(chunk):
                continue
            chunk = chunk.copy()
            t_offset = int(chunk["t"][0]) if t_offset is None else t_offset
            chunk["t"] -= t_offset
            yield chunk, [(int(chunk["t"][-1]), 0, len(chunk))]

    def head_samples(self, t0: int, t1: int) -> tuple[np.ndarray, np.ndarray]:
        """Head-angle samples with ``t0 <= t <= t1`` and the one before (none for imports)."""
        t, angle = self._head
        a = max(int(np.searchsorted(t, t0, side="left")) - 1, 0)
        b = int(np.searchsorted(t, t1, side="right"))
        return t[a:b], angle[a:b]

    def close(self) -> None:
        if self._rec is not None:
            self._rec.close()


_CHAIN_STAGE = {"snn": "snn", "lines": "pole", "pole": "pole", "depth": "depth",
                "headmotion": "depth", "control": "control", "all": "control"}


def runs_headmotion(stage: str) -> bool:
    """Whether ``--stage`` includes the head-motion analysis."""
    return REPLAY_STAGES.index(stage) >= REPLAY_STAGES.index("headmotion")


def resolve_configs(sets: Sequence[str] = (), *, stage: str = "pole",
                    slot_ms: float | None = None, detector: str | None = None,
                    stored: dict | None = None) -> dict:
    """Defaults, then the recording's own stored configuration (so a replay computes what
    the online loop did), then ``--stage``/``--slot-ms``/``--detector``, then ``--set``."""
    if stage not in REPLAY_STAGES:
        raise EventkitError(f"--stage {stage}: choose one of {', '.join(REPLAY_STAGES)}")
    early = [f"perception.last_stage={_CHAIN_STAGE[stage]}",
             f"perception.lines={str(stage in ('lines', 'all')).lower()}"]
    if slot_ms is not None:
        early += [f"pole.slot_ms={slot_ms}", f"framehough.slot_ms={slot_ms}"]
    if detector is not None:
        early.append(f"perception.detector={detector}")
    configs = default_configs() | {"replay": ReplayConfig()}
    configs = from_jsonable(configs, stored or {})
    return apply_overrides(configs, [*early, *sets])


def output_path(input_path: Path, out: str | os.PathLike | None, *, many: bool = False,
                mkdir: bool = True) -> Path:
    """``--out`` ending in .h5 is the file; else a folder for ``<name>.replay.h5`` (created
    unless ``mkdir`` is false)."""
    name = input_path.name.removesuffix(".h5") if input_path.suffix == ".h5" else input_path.stem
    filename = f"{name}.replay.h5"
    if out is None:
        return input_path.with_name(filename)
    out = Path(out)
    if out.suffix == ".h5":
        if many:
            raise EventkitError(f"--out {out}: several inputs need a folder, not one .h5 file")
        return out
    if mkdir:
        out.mkdir(parents=True, exist_ok=True)
    return out / filename


def replay_file(path: str | os.PathLike, *, stage: str = "pole",
                out: str | os.PathLike | None = None, sets: Sequence[str] = (),
                slot_ms: float | None = None, detector: str | None = None,
                force: bool = False, width: int | None = None, height: int | None = None,
                progress: bool | None = None, many: bool = False) -> ReplayResult:
    """Replay one recording (or importable file) through the stages up to ``stage``.

    Returns
    -------
    ReplayResult
        Paths, number of events and of rows written per group, wall time.

    Raises
    ------
    EventkitError
        Bad input, config or output path; no file is left under the output name.
    """
    started = time.perf_counter()
    source = EventInput(path, width=width, height=height)
    try:
        configs = resolve_configs(sets, stage=stage,
                                  slot_ms=slot_ms, detector=detector,
                                  stored=source.stored_config)
        chain = Perception(configs, camera=source.camera)
        target = output_path(source.path, out, many=many)
        head = _headmotion(source, stage)
        result = _replay(source, chain, configs, stage, target, force, progress, head)
    finally:
        source.close()
    return dataclasses.replace(result, seconds=time.perf_counter() - started)


def _headmotion(source: EventInput, stage: str):
    """The ``/headmotion`` group, for stages that include it and recordings that allow it."""
    if not runs_headmotion(stage):
        return None
    has_truth = source._rec is not None and GROUND_TRUTH in source._rec.h5
    if not has_truth and stage != "headmotion":
        return None  # "control"/"all" on real data: the event chain still runs
    if not has_truth:
        raise EventkitError(
            f"{source.path}: --stage headmotion needs /ground_truth (a simulated recording); "
            "real recordings have no camera trajectory")
    from pipelines.headmotion import headmotion_group

    return headmotion_group(source._rec)


def _replay(source: EventInput, chain: Perception, configs, stage, target, force, progress,
            head=None):
    out = ReplayWriter(target, source=source.path, force=force)
    n_events, t_last = 0, 0
    with out:
        out.start(stage=stage, source_format=source.format, configs=configs,
                  width=source.width, height=source.height,
                  groups={group: GROUP_DTYPES[group] for group in chain.groups},
                  detector=chain.detector_provenance)
        window_us = int(round(configs["replay"].window_ms * 1000))
        with tqdm(total=source.n_events, desc=f"replay {source.path.name}", unit="ev",
                  unit_scale=True, disable=None if progress is None else not progress) as bar:
            t_prev = 0
            with contextlib.closing(detected(source.reads(window_us), chain)) as windows:
                for events, until, lines in windows:
                    head_t, head_angle = source.head_samples(t_prev, until)
                    out.append_rows(chain.downstream(lines, events, until=until,
                                                     head_t_us=head_t, head_angle_rad=head_angle))
                    t_prev = until
                    n_events += len(events)
                    t_last = int(events["t"][-1]) if len(events) else t_last
                    bar.update(len(events))
        head_t, head_angle = source.head_samples(t_prev, np.iinfo(np.int64).max)
        out.append_rows(chain.finish(head_t_us=head_t, head_angle_rad=head_angle))
        if head is not None:
            attrs, datasets = head
            out.write_group(HEADMOTION, datasets, attrs)
        out.finish(events=n_events)
    return ReplayResult(source.path, target, n_events, out.rows, 0.0, t_last / 1e6)
