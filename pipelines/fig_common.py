"""What the figures of :mod:`pipelines.figures` share: the canvas, the warning, missing data.

Matplotlib is used through its Agg canvas directly (no ``pyplot``, no global backend
switch), so figures can be made from any thread and no window ever opens.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from eventkit.io.replayfile import read_dataset

DPI = 150
"""Resolution of the PNGs, dots per inch."""


class FigureSkippedWarning(UserWarning):
    """A figure could not be made from the given files (the message says what is missing)."""


class Missing(Exception):
    """Raised by a reader when the data a figure needs is not in the files."""


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty figure of that size (inches) on its own Agg canvas."""
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)  # the Agg backend, explicitly, for this figure only
    return fig


def xy_columns(h5, name: str) -> np.ndarray | None:
    """The x, y columns of an (N, >=2) dataset, float64; None when absent or misshapen."""
    pos = read_dataset(h5, name, ndim=2)
    return None if pos is None or pos.shape[1] < 2 else pos[:, :2].astype(np.float64)


def empty(dtype) -> np.ndarray:
    """A 0-length array of ``dtype`` (a series a file does not have)."""
    return np.empty(0, dtype)
