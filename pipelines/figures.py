"""The paper's Figures 5, 7 and 8 from a recording (and optionally its replay), as PNGs.

- Figure 5 (``fig5_head_motion.png``): the head's lateral trajectory while going straight,
  its amplitude spectrum with the dominant peak marked, and the reconstructed sinusoid,
  compared with the paper's 0.112 m at 0.319 Hz (Sect. 6).
- Figure 7 (``fig7_width_distance.png``): the pole's width in px over time (upper graph) and
  the distance to the pole over time (lower graph): detections and estimates against ground
  truth.
- Figure 8 (``fig8_control.png``): the control signal (−1 left, 0 straight, +1 right) over
  time, and the head module's trajectory in the floor plane with the pole.

Each figure is one module (:mod:`pipelines.fig5_head_motion`,
:mod:`pipelines.fig7_width_distance`, :mod:`pipelines.fig8_control`), whose names this one
re-exports. Reading and plotting are apart: ``read_*`` functions return plain arrays in small
frozen dataclasses (:class:`HeadTrajectory`, :class:`WidthDistance`, :class:`ControlTrack`),
the ``plot_*`` functions turn those into a :class:`matplotlib.figure.Figure`, and
:func:`make_figures` ties them together and writes the files. Matplotlib is used through its
Agg canvas directly (no ``pyplot``, no global backend switch; :mod:`pipelines.fig_common`),
so figures can be made from any thread and no window ever opens.

Notes
-----
Times in the data are integer µs relative to the recording's ``t_offset`` (as in
``/events/t``); the plots show seconds. Lateral positions are m, + to the right of the
direction of travel (:func:`eventkit.perception.headmotion.lateral_line`).

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 40_000_000, 20_000)                       # 40 s at 50 Hz
>>> y = 0.112 * np.sin(2 * np.pi * 0.319 * t * 1e-6)
>>> f, a = amplitude_spectrum(t, y)
>>> round(float(f[np.argmax(a)]), 2), round(float(a.max()), 3)
(0.32, 0.112)
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable
from pathlib import Path

from matplotlib.figure import Figure

from eventkit._version import __version__
from eventkit.errors import EventkitError
from eventkit.io.publish import written_atomically
from eventkit.io.recording import Recording
from eventkit.io.replayfile import open_replay
from eventkit.perception.headmotion import amplitude_spectrum
from pipelines import fig5_head_motion, fig7_width_distance, fig8_control
from pipelines.fig5_head_motion import (
    MIN_STRAIGHT_S,
    PAPER_HEAD_AMPLITUDE_M,
    PAPER_HEAD_FREQUENCY_HZ,
    HeadTrajectory,
    plot_head_motion,
    read_ground_truth_lateral,
    read_head_trajectory,
)
from pipelines.fig7_width_distance import (
    WidthDistance,
    compare_with_truth,
    plot_width_distance,
    read_width_distance,
)
from pipelines.fig8_control import ControlTrack, command_steps, plot_control, read_control
from pipelines.fig_common import DPI, FigureSkippedWarning, Missing

__all__ = [
    "DPI",
    "FIGURE_FILES",
    "MIN_STRAIGHT_S",
    "PAPER_HEAD_AMPLITUDE_M",
    "PAPER_HEAD_FREQUENCY_HZ",
    "ControlTrack",
    "FigureSkippedWarning",
    "HeadTrajectory",
    "WidthDistance",
    "amplitude_spectrum",
    "command_steps",
    "compare_with_truth",
    "make_figures",
    "plot_control",
    "plot_head_motion",
    "plot_width_distance",
    "read_control",
    "read_ground_truth_lateral",
    "read_head_trajectory",
    "read_width_distance",
]

FIGURE_FILES = {
    "fig5": "fig5_head_motion.png",
    "fig7": "fig7_width_distance.png",
    "fig8": "fig8_control.png",
}
"""Figure key -> file name written into ``out_dir``."""

_MAKERS: dict[str, Callable[..., tuple[Figure, dict]]] = {
    "fig5": fig5_head_motion.figure,
    "fig7": fig7_width_distance.figure,
    "fig8": fig8_control.figure,
}
"""Figure key -> ``figure(rec_h5, replay_h5) -> (Figure, the data it was drawn from)``."""


# ----------------------------------------------------------------------------- writing


def _save(fig: Figure, path: Path, metadata: dict[str, str]) -> None:
    """Write ``fig`` as PNG under a temporary name, then rename it to ``path``."""
    with written_atomically(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata=metadata)


def _open_replay(replay_path: Path, recording_path: Path):
    h5 = open_replay(replay_path)
    source = h5.attrs.get("input")
    if source is not None and Path(str(source)).name != recording_path.name:
        warnings.warn(f"{replay_path}: replays {source}, not {recording_path}",
                      FigureSkippedWarning, stacklevel=3)
    return h5


def make_figures(recording_path: str | os.PathLike, out_dir: str | os.PathLike, *,
                 replay_path: str | os.PathLike | None = None) -> list[Path]:
    """Write the paper's Figures 5, 7 and 8 for one recording as PNGs into ``out_dir``.

    Parameters
    ----------
    recording_path : path-like
        An eventkit recording (``eventkit record`` output or an imported file).
    out_dir : path-like
        Folder for :data:`FIGURE_FILES` (created if needed; existing figures are replaced).
    replay_path : path-like, optional
        Its replay (``eventkit replay ... --stage control``): detections, depths and decisions
        are then taken from the replay, and Figure 8 also shows the replay's decisions.

    Returns
    -------
    list of Path
        The PNGs written, in figure order. A figure whose data is not in the files is skipped
        with a :class:`FigureSkippedWarning` saying what is missing.

    Raises
    ------
    EventkitError
        The recording or replay cannot be read, ``out_dir`` cannot be written, or no figure
        at all can be made (the message lists what each one lacks).

    Notes
    -----
    Each PNG is written as ``<name>.partial`` and renamed. Its metadata (PNG text chunks)
    hold ``Title``, ``Software`` (``eventkit <version>``), ``Source`` (the recording) and
    ``eventkit_config``: JSON with the figure, the input paths, the eventkit version and the
    datasets it was drawn from.
    """
    recording_path = Path(recording_path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise EventkitError(f"--out {out_dir}: is a file; give a folder for the figures")
    rec = Recording(recording_path)  # validates: NotARecordingError etc.
    replay_h5 = None
    try:
        if replay_path is not None:
            replay_path = Path(replay_path)
            replay_h5 = _open_replay(replay_path, recording_path)
        return _make_all(rec, recording_path, out_dir, replay_h5, replay_path)
    finally:
        if replay_h5 is not None:
            replay_h5.close()
        rec.close()


def _make_all(rec: Recording, recording_path: Path, out_dir: Path, replay_h5,
              replay_path: Path | None) -> list[Path]:
    h5 = rec.h5
    made, missing = [], []
    for key, make in _MAKERS.items():
        try:
            made.append((key, *make(h5, replay_h5)))
        except Missing as e:
            missing.append((key, str(e)))
    if not made:
        raise EventkitError(f"{recording_path}: no figure can be made; "
                            + "; ".join(f"{key}: {why}" for key, why in missing))
    for key, why in missing:
        warnings.warn(f"{recording_path}: {FIGURE_FILES[key]} skipped: {why}",
                      FigureSkippedWarning, stacklevel=3)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise EventkitError(f"--out {out_dir}: cannot create the folder ({e})") from e
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise EventkitError(f"--out {out_dir}: folder is not writable; choose another")
    written = []
    for key, fig, sources in made:
        config = {"figure": key, "recording": str(recording_path.resolve()),
                  "replay": None if replay_path is None else str(replay_path.resolve()),
                  "eventkit_version": __version__,
                  "recording_created_by": str(h5.attrs.get("created_by", "")),
                  "sources": sources}
        title = fig.axes[0].get_title().split("\n")[0]
        metadata = {"Title": title, "Software": f"eventkit {__version__}",
                    "Source": str(recording_path.resolve()),
                    "eventkit_config": json.dumps(config, sort_keys=True, default=float)}
        path = out_dir / FIGURE_FILES[key]
        _save(fig, path, metadata)
        written.append(path)
    return written
