"""Batch replay: run recordings through the perception stages, write ``<name>.replay.h5``.

The stage objects are the very ones the online loop uses (:mod:`eventkit.snn`,
:mod:`eventkit.pole`, ...); replay is a loop over event windows feeding them.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from eventkit._version import __version__
from eventkit.camera import Camera
from eventkit.config import apply_overrides, dumps
from eventkit.errors import ConfigError, EventkitError
from eventkit.events import SPIKE_DTYPE
from eventkit.framehough import FrameHough, FrameHoughConfig
from eventkit.h5out import H5Output
from eventkit.importers import detect_format, open_source
from eventkit.pole import POLE_DTYPE, PoleConfig, PoleDetector
from eventkit.recording import Recording
from eventkit.snn import HoughSNN, SNNConfig

STAGES = ("snn", "pole")
"""Stages ``--stage`` accepts, in pipeline order; a stage runs all those before it."""

DETECTORS = ("snn", "opencv")
"""Line detectors: the spiking Hough network, or the frame-based OpenCV baseline."""

GROUP_DTYPES = {"snn": SPIKE_DTYPE, "framehough": SPIKE_DTYPE, "pole": POLE_DTYPE}
"""Output group of each stage and the dtype of its rows (columns = fields)."""


@dataclass(frozen=True, kw_only=True)
class ReplayConfig:
    """How replay feeds the stages."""

    window_ms: float = 50.0
    """Events are read and fed in windows of this length, ms (memory holds one window)."""
    detector: str = "snn"
    """Line detector: ``snn`` (the paper's network) or ``opencv`` (frame-based baseline)."""

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise ConfigError(f"replay.detector={self.detector!r}: choose one of {DETECTORS}")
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

    An importable file is read as :func:`eventkit.convert.convert` would store it
    (``t_offset`` = the first event's time), so replaying it directly or after conversion
    gives the same result.
    """

    def __init__(self, path: str | os.PathLike, *, width: int | None = None,
                 height: int | None = None):
        self.path = Path(path)
        self.format = detect_format(self.path)
        if self.format == "eventkit":
            self._rec = Recording(self.path)
            self.width, self.height = self._rec.width, self._rec.height
            self.n_events: int | None = len(self._rec)
        else:
            self._rec = None
            self._src = open_source(self.path, self.format, width=width, height=height)
            self.width, self.height = self._src.width, self._src.height
            self.n_events = None

    def windows(self, window_us: int) -> Iterator[tuple[np.ndarray, int]]:
        """Yield ``(events, until)``: the stream is complete before ``until`` µs."""
        if self._rec is not None:
            for start, events in self._rec.iter_time_windows(window_us):
                yield events, start + window_us
            return
        t_offset = None
        for chunk in self._src.chunks():
            if not len(chunk):
                continue
            chunk = chunk.copy()
            t_offset = int(chunk["t"][0]) if t_offset is None else t_offset
            chunk["t"] -= t_offset
            yield chunk, int(chunk["t"][-1])

    def close(self) -> None:
        if self._rec is not None:
            self._rec.close()


def default_configs(width: int = 128, height: int = 128) -> dict[str, Any]:
    """Every stage's default configuration for a ``width`` x ``height`` sensor."""
    camera = Camera(width=width, height=height)
    return {
        "replay": ReplayConfig(),
        "snn": SNNConfig(),
        "framehough": FrameHoughConfig(sensor_width=width, sensor_height=height),
        "pole": PoleConfig.for_camera(camera),
    }


def resolve_configs(width: int, height: int, sets: Sequence[str] = (), *,
                    slot_ms: float | None = None, detector: str | None = None) -> dict:
    """Defaults, then ``--slot-ms``/``--detector``, then ``--set`` overrides (last wins)."""
    early = []
    if slot_ms is not None:
        early += [f"pole.slot_ms={slot_ms}", f"framehough.slot_ms={slot_ms}"]
    if detector is not None:
        early.append(f"replay.detector={detector}")
    return apply_overrides(default_configs(width, height), [*early, *sets])


def output_path(input_path: Path, out: str | os.PathLike | None, *, many: bool = False) -> Path:
    """``--out`` ending in .h5 is the file; else a folder for ``<name>.replay.h5``."""
    name = input_path.name.removesuffix(".h5") if input_path.suffix == ".h5" else input_path.stem
    filename = f"{name}.replay.h5"
    if out is None:
        return input_path.with_name(filename)
    out = Path(out)
    if out.suffix == ".h5":
        if many:
            raise EventkitError(f"--out {out}: several inputs need a folder, not one .h5 file")
        return out
    out.mkdir(parents=True, exist_ok=True)
    return out / filename


def build_stages(stage: str, configs: dict, width: int, height: int) -> list[tuple[str, Any]]:
    """The ``(group, stage object)`` chain that ``--stage`` asks for."""
    if stage not in STAGES:
        raise EventkitError(f"--stage {stage}: choose one of {', '.join(STAGES)}")
    if configs["replay"].detector == "opencv":
        chain = [("framehough", FrameHough(configs["framehough"]))]
    else:
        chain = [("snn", HoughSNN(configs["snn"], width=width, height=height))]
    if STAGES.index(stage) >= STAGES.index("pole"):
        chain.append(("pole", PoleDetector(configs["pole"])))
    return chain


def _columns(rows: np.ndarray) -> dict[str, np.ndarray]:
    return {name: rows[name] for name in rows.dtype.names}


def _run_chain(chain, events, until, out: H5Output, counts: dict[str, int]) -> None:
    data = events
    for group, stage in chain:
        data = stage.process(data, until=until) if group != "snn" else stage.process(data)
        out.append_columns(group, _columns(data))
        counts[group] += len(data)


def _finish_chain(chain, out: H5Output, counts: dict[str, int]) -> None:
    for i, (group, stage) in enumerate(chain):
        rest = stage.finish()
        # what an earlier stage still had pending flows through the later ones
        for later_group, later in chain[i + 1:]:
            rest_out = later.process(rest) if len(rest) else rest[:0]
            out.append_columns(later_group, _columns(rest_out))
            counts[later_group] += len(rest_out)
        out.append_columns(group, _columns(rest))
        counts[group] += len(rest)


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
        configs = resolve_configs(source.width, source.height, sets, slot_ms=slot_ms,
                                  detector=detector)
        chain = build_stages(stage, configs, source.width, source.height)
        target = output_path(source.path, out, many=many)
        result = _replay(source, chain, configs, stage, target, force, progress)
    finally:
        source.close()
    return dataclasses.replace(result, seconds=time.perf_counter() - started)


def _replay(source: EventInput, chain, configs, stage, target, force, progress):
    out = H5Output(target, force=force)
    counts = {group: 0 for group, _ in chain}
    n_events, t_last = 0, 0
    with out:
        out.h5.attrs.update({
            "created_by": f"eventkit {__version__}", "input": str(source.path.resolve()),
            "input_format": source.format, "stage": stage, "config": dumps(configs),
            "sensor_width": source.width, "sensor_height": source.height, "complete": False,
        })
        for group, _ in chain:
            for name, dt in GROUP_DTYPES[group].fields.items():
                out.create(f"{group}/{name}", dt[0])
        window_us = int(round(configs["replay"].window_ms * 1000))
        with tqdm(total=source.n_events, desc=f"replay {source.path.name}", unit="ev",
                  unit_scale=True, disable=None if progress is None else not progress) as bar:
            for events, until in source.windows(window_us):
                _run_chain(chain, events, until, out, counts)
                n_events += len(events)
                t_last = int(events["t"][-1]) if len(events) else t_last
                bar.update(len(events))
        _finish_chain(chain, out, counts)
        out.h5.attrs["events"] = n_events
        out.h5.attrs["complete"] = True
    return ReplayResult(source.path, target, n_events, counts, 0.0, t_last / 1e6)
