"""Frame-based baseline: OpenCV's Hough transform on per-slot event images.

Instead of the spiking network, accumulate each time slot's events into one binary image per
polarity (ON and OFF apart), run :func:`cv2.HoughLines` (the standard Hough transform, 1 px
by 1° accumulator) on each, and emit one record per line found, in the spike layout
(``t, theta, rho, polarity`` plus the accumulator's ``votes``), so that
:class:`eventkit.perception.pole.detector.PoleDetector` consumes it unchanged.

Notes
-----
OpenCV writes a line as ``x·cos θ' + y·sin θ' = ρ'`` with ``θ'`` in [0, π) (0 = vertical
line) and ``ρ'`` possibly negative; ours (the paper's Eq. 1) is ``x·sin θ + y·cos θ = ρ`` with
``θ`` in 0…179° (90 = vertical) and ``ρ`` in 1…n_rho
(180 on the DVS128). The normals ``(cos θ', sin θ')`` and
``(sin θ, cos θ)`` agree when ``θ = 90° − θ'``; where that is negative, ``θ = 270° − θ'`` with
``ρ = −ρ'`` (the same line, its normal flipped). Lines whose ``ρ`` then lies outside 1…180 are
dropped, as the network has no neuron for them. See :func:`opencv_to_hough`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from eventkit.camera import Camera, CameraBound
from eventkit.config import check_ints
from eventkit.errors import ConfigError, EventkitError
from eventkit.events import check_bounds, check_monotonic
from eventkit.perception._snn_kernel import rho_count
from eventkit.perception.slots import advance, check_not_before, slot_runs

FRAME_LINE_DTYPE = np.dtype([("t", "<i8"), ("theta", "<i2"), ("rho", "<i2"),
                             ("polarity", "i1"), ("votes", "<i4")])
"""dtype of a frame-Hough line: the fields of :data:`~eventkit.events.SPIKE_DTYPE` (``t`` µs =
the middle of the slot, ``theta`` deg 0–179, ``rho`` px 1–180, ``polarity`` ±1) and
``votes``, the accumulator count (distinct pixels on the line)."""

_EVENT_FIELDS = ("t", "x", "y", "p")


@dataclass(frozen=True, kw_only=True)
class FrameHoughConfig(CameraBound):
    """Parameters of :class:`FrameHough`.

    Examples
    --------
    >>> FrameHoughConfig().threshold
    40
    """

    slot_ms: float = 50.0
    """Time slot, ms (paper, Sect. 6: the 50 ms V-REP step; the same as the pole's)."""
    threshold: int = 40
    """Accumulator threshold, pixels on the line (ours: as many as the network's threshold
    of 40 events; OpenCV returns lines with more votes than this)."""
    min_count: int = 1
    """Events a pixel needs in the slot to be set in the binary image (ours)."""
    max_lines: int = 50
    """Most lines kept per polarity and slot, strongest first (ours)."""
    nms_radius: int = 3
    """A line is dropped if a stronger one lies within ± this many degrees and px (ours: the
    network's 7×7 local inhibition, so that one edge gives one line); 0 keeps all."""

    def __post_init__(self) -> None:
        if not (isinstance(self.slot_ms, int | float) and math.isfinite(self.slot_ms)
                and round(self.slot_ms * 1000) >= 1):
            raise ConfigError(f"framehough.slot_ms={self.slot_ms!r}: must be >= 0.001 ms")
        check_ints("framehough", self, ("threshold", "min_count", "max_lines"), minimum=1)
        check_ints("framehough", self, ("nms_radius",), minimum=0)

    @property
    def slot_us(self) -> int:
        """The time slot in integer µs."""
        return int(round(self.slot_ms * 1000))


def opencv_to_hough(rho_cv, theta_cv_rad, n_rho: int = 180):
    """Convert OpenCV's ``(ρ', θ')`` to the paper's ``(θ, ρ)`` on the 1° / 1 px grid.

    Parameters
    ----------
    rho_cv : (N,) float ndarray
        OpenCV's ``ρ'``, px (may be negative).
    theta_cv_rad : (N,) float ndarray
        OpenCV's ``θ'``, rad, in [0, π).

    Returns
    -------
    theta : (N,) int64 ndarray
        deg, 0…179.
    rho : (N,) int64 ndarray
        px, rounded half up.
    valid : (N,) bool ndarray
        ``1 <= rho <= n_rho`` (the network's grid: 180 on the DVS128,
        :func:`~eventkit.perception.snn.rho_count` of the sensor).

    Examples
    --------
    >>> th, r, ok = opencv_to_hough(np.array([40.0, 30.0, -39.0]),
    ...                             np.deg2rad([0.0, 90.0, 179.0]))
    >>> th.tolist(), r.tolist(), ok.tolist()   # x = 40; y = 30; near-vertical at x ≈ 39
    ([90, 0, 91], [40, 30, 39], [True, True, True])
    """
    th_cv = np.rint(np.rad2deg(np.asarray(theta_cv_rad, np.float64))).astype(np.int64)
    theta = 90 - th_cv
    rho = np.asarray(rho_cv, np.float64).copy()
    flip = (theta < 0) | (theta >= 180)
    theta = np.where(theta < 0, theta + 180, np.where(theta >= 180, theta - 180, theta))
    rho[flip] = -rho[flip]
    rho_i = np.floor(rho + 0.5).astype(np.int64)
    return theta, rho_i, (rho_i >= 1) & (rho_i <= n_rho)


def hough_lines(image: np.ndarray, *, threshold: int = 40, max_lines: int = 50,
                nms_radius: int = 3) -> np.ndarray:
    """OpenCV's standard Hough transform of a binary image, in the paper's convention.

    Parameters
    ----------
    image : (H, W) ndarray
        Nonzero pixels vote.
    threshold, max_lines, nms_radius : int
        See :class:`FrameHoughConfig`.

    Returns
    -------
    lines : (K, 3) int64 ndarray
        Columns ``theta`` (deg), ``rho`` (px), ``votes``; strongest first (ties: OpenCV's
        order), at most ``max_lines``, only lines with ``1 <= rho <= n_rho`` (the grid of
        the image's size, as the network's), none within
        ``nms_radius`` (in θ and in ρ, no wrap) of a stronger one.

    Examples
    --------
    >>> img = np.zeros((128, 128), np.uint8); img[:, 40] = 1    # the vertical line x = 40
    >>> hough_lines(img, threshold=100)[0].tolist()
    [90, 40, 128]
    """
    img = np.ascontiguousarray((np.asarray(image) != 0).astype(np.uint8) * 255)
    found = cv2.HoughLinesWithAccumulator(img, 1, np.pi / 180, int(threshold))
    if found is None or len(found) == 0:
        return np.empty((0, 3), np.int64)
    found = np.asarray(found, np.float64).reshape(-1, 3)
    height, width = img.shape
    theta, rho, ok = opencv_to_hough(found[:, 0], found[:, 1], rho_count(width, height))
    votes = np.rint(found[:, 2]).astype(np.int64)
    out = np.stack([theta, rho, votes], axis=1)[ok]
    out = out[np.argsort(-out[:, 2], kind="stable")]
    if nms_radius > 0:
        keep = []
        for i in range(out.shape[0]):
            if len(keep) == max_lines:
                break
            near = [j for j in keep if abs(out[j, 0] - out[i, 0]) <= nms_radius
                    and abs(out[j, 1] - out[i, 1]) <= nms_radius]
            if not near:
                keep.append(i)
        out = out[keep]
    return out[:max_lines]


@dataclass
class FrameHoughState:
    """Explicit state of :class:`FrameHough` (made by :meth:`FrameHough.reset`)."""

    slot: int | None = None
    """Index of the open slot, or None before the first event."""
    counts: np.ndarray | None = None
    """(2, H, W) int32 event counts of the open slot: [0] OFF, [1] ON."""
    last_t: int | None = None
    """Timestamp of the last event, µs."""
    complete_until: int | None = None
    """The stream is complete before this time, µs."""
    seen: int = 0
    """Events received so far (for error messages)."""
    pending: bool = False
    """Whether the open slot has received events."""


class FrameHough:
    """Streaming frame-based line detector (the baseline for the spiking network).

    Parameters
    ----------
    config : FrameHoughConfig, optional
    camera : Camera, optional
        The sensor (by default the config's, the DVS128).

    Notes
    -----
    Slot ``k`` holds the events with ``k·slot ≤ t < (k+1)·slot`` µs. Its lines carry
    ``t = k·slot + slot // 2``, the slot's middle: the time an image of the whole slot stands
    for (the robust pole method moves its column from there to the slot's end), and inside
    the slot, so that a :class:`~eventkit.perception.pole.detector.PoleDetector` with the same
    ``slot_ms`` puts
    them in the same slot (and stamps its pole ``(k+1)·slot``). A slot is closed as in the
    pole detector: by an event of a later slot, by ``process(events, until=u)`` for slots
    ending at or before ``u``, or by :meth:`finish`. Within a slot: ON lines first, then
    OFF, each strongest first.

    Examples
    --------
    >>> from eventkit.events import make_events
    >>> ys = np.arange(128)
    >>> ev = make_events(np.arange(128), np.full(128, 40), ys, np.ones(128))
    >>> lines = FrameHough(FrameHoughConfig(threshold=100)).finish_with(ev)
    >>> lines[["t", "theta", "rho", "polarity"]][0].tolist()
    (25000, 90, 40, 1)
    """

    def __init__(self, config: FrameHoughConfig | None = None, *,
                 camera: Camera | None = None):
        self.config = (config if config is not None else FrameHoughConfig()).on(camera)
        self.reset()

    def reset(self) -> None:
        """Return to the state of a freshly built detector."""
        cfg = self.config
        self.state = FrameHoughState(
            counts=np.zeros((2, cfg.sensor_height, cfg.sensor_width), np.int32))

    def process(self, events: np.ndarray, until: int | None = None) -> np.ndarray:
        """Consume events; return the lines of the slots this closes.

        Parameters
        ----------
        events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
            Time-ordered events.
        until : int, optional
            The stream is complete before this time, µs.

        Returns
        -------
        lines : (M,) structured ndarray of :data:`FRAME_LINE_DTYPE`
        """
        names = getattr(getattr(events, "dtype", None), "names", None) or ()
        if any(f not in names for f in _EVENT_FIELDS) or events.ndim != 1:
            raise EventkitError(
                f"framehough: expected a 1-D event array with fields {_EVENT_FIELDS} "
                f"(eventkit.events.EVENT_DTYPE), got dtype {getattr(events, 'dtype', None)}"
            )
        cfg = self.config
        st = self.state
        t = events["t"]
        check_monotonic(t, previous=st.last_t, offset=st.seen, where="framehough: events")
        check_bounds(events, cfg.sensor_width, cfg.sensor_height, offset=st.seen,
                     where="framehough")
        check_not_before(t, st.complete_until, "framehough: event")
        out = []
        for kk, a, b in slot_runs(t, cfg.slot_us):
            if st.slot is not None and kk != st.slot and st.pending:
                out.append(self._close())
            st.slot = kk
            e = events[a:b]
            np.add.at(st.counts, ((e["p"] != 0).astype(np.intp), e["y"].astype(np.intp),
                                  e["x"].astype(np.intp)), 1)
            st.pending = True
        if t.size:
            st.last_t = int(t[-1])
            st.seen += int(t.size)
        if until is not None:
            st.complete_until = advance(st.complete_until, until)
            if st.pending and (st.slot + 1) * cfg.slot_us <= int(until):
                out.append(self._close())
        return _stack(out)

    def finish(self) -> np.ndarray:
        """Close the open slot; return its lines."""
        return _stack([self._close()] if self.state.pending else [])

    def finish_with(self, events: np.ndarray) -> np.ndarray:
        """``process(events)`` then :meth:`finish`, concatenated (a whole stream at once)."""
        return np.concatenate([self.process(events), self.finish()])

    def _close(self) -> np.ndarray:
        cfg = self.config
        st = self.state
        t_line = st.slot * cfg.slot_us + cfg.slot_us // 2
        parts = []
        for pol, plane in ((1, 1), (-1, 0)):
            lines = hough_lines(st.counts[plane] >= cfg.min_count, threshold=cfg.threshold,
                                max_lines=cfg.max_lines, nms_radius=cfg.nms_radius)
            rec = np.empty(lines.shape[0], FRAME_LINE_DTYPE)
            rec["t"] = t_line
            rec["theta"] = lines[:, 0]
            rec["rho"] = lines[:, 1]
            rec["polarity"] = pol
            rec["votes"] = lines[:, 2]
            parts.append(rec)
        st.counts[...] = 0
        st.pending = False
        return np.concatenate(parts)


def _stack(parts: list) -> np.ndarray:
    if not parts:
        return np.empty(0, FRAME_LINE_DTYPE)
    return np.concatenate(parts)
