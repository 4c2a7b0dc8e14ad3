"""Turn decisions from the pole's position (Algorithm 3 of the paper).

``poleOffset = d·(l − 64)·tan(φ/2)/64`` is the pole's lateral offset from the camera's axis
(m, signed: the paper's ``|l − 64|`` loses the side); ``cameraOffset = a·sin θ_head + b`` is
the camera's own lateral offset from the body's axis (Eq. 5); ``offset = poleOffset +
cameraOffset``. The command is −1 (turn left) if ``offset < −ε``, +1 (turn right) if
``offset > ε``, else 0 (straight).

Notes
-----
Signs: ``offset`` and both its terms are + to the right. A pole right of the image centre
(``l > 64``, columns grow to the right) has ``poleOffset > 0``; a camera displaced to the right
of the body's axis sees the pole further right of the body than of itself, so its offset adds.
``a`` and ``b`` must be fitted (:func:`eventkit.headmotion.fit_camera_offset_model`) with the
same head-angle definition and the same lateral sign as the controller receives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from eventkit.errors import ConfigError, EventkitError
from eventkit.events import check_monotonic

CONTROL_DTYPE = np.dtype([("t", "<i8"), ("offset", "<f8"), ("command", "i1")])
"""dtype of a decision: ``t`` µs (the pole's), ``offset`` m (+ = target to the right),
``command`` int8 (−1 left, 0 straight, +1 right)."""

CONTROL_INPUT_DTYPE = np.dtype([("t", "<i8"), ("offset_px", "<f4"), ("distance", "<f8"),
                                ("distance_robust", "<f8"), ("head_angle", "<f8")])
"""dtype of the controller's input, one row per pole detection: ``t`` µs, ``offset_px`` the
pole's column ``l`` (px), ``distance`` / ``distance_robust`` m (from
:data:`eventkit.depth.DEPTH_DTYPE`), ``head_angle`` rad (NaN: unknown). Build it with
:func:`control_inputs`."""

DEPTH_FIELDS = ("robust", "paper")


@dataclass(frozen=True, kw_only=True)
class ControlConfig:
    """Parameters of :class:`Controller` and :func:`decide`.

    Examples
    --------
    >>> ControlConfig().deadband_m, ControlConfig().model_a
    (0.05, -0.124)
    """

    deadband_m: float = 0.05
    """ε, m (ours; the paper's ``offset == 0`` never happens with real numbers). 0.05 m is
    two pixels of column noise at the farthest range (2.5 m: 1 px = 2.5 cm), so noise there
    does not toggle the command, and it is well below the head's 0.112 m swing, which the
    camera offset must cancel."""
    fov_deg: float = 65.0
    """Horizontal field of view φ, deg (paper, Sect. 5: 65°)."""
    width: int = 128
    """Sensor width, px (DVS128); ``l`` is compared with ``width / 2`` (paper: 64)."""
    model_a: float = -0.124
    """Eq. 5 ``a``, m (paper, Sect. 6)."""
    model_b: float = -0.010
    """Eq. 5 ``b``, m (paper, Sect. 6)."""
    depth: str = "robust"
    """Which distance to use: ``"robust"`` (ours, default: far more accurate, see
    docs/algorithms.md) or ``"paper"`` (Eq. 4)."""
    hold_s: float = 1.0
    """When the distance is NaN, reuse the last valid one if at most this old, s (ours; at
    0.04 m/s the robot closes 4 cm in 1 s, under 10 % of the nearest range); otherwise no
    decision is emitted. 0 disables the fallback."""
    min_distance_m: float = 0.3
    """Distances below this are clipped to it, m (ours: at long range both estimators
    return a few centimetres from width noise (docs/algorithms.md), which would shrink the
    pole offset under the camera offset and let the head's swing steer)."""
    max_distance_m: float = 5.0
    """Distances above this are clipped to it, m (ours; beyond it the pole is 2 px wide)."""
    default_distance_m: float = 1.5
    """Distance used when none is valid (NaN and not held), m, so that every detection
    steers by its bearing (ours; 0 emits no decision, as the paper before its 10th
    detection). Measured in paper case 1: without it the depth was NaN for seconds, the last
    command (+1) stayed in force while the pole drifted out of view, and the robot turned
    away for good."""

    def __post_init__(self) -> None:
        if isinstance(self.deadband_m, bool) or not (
                isinstance(self.deadband_m, int | float) and self.deadband_m >= 0
                and math.isfinite(self.deadband_m)):
            raise ConfigError(f"control.deadband_m={self.deadband_m!r}: must be >= 0, m")
        if isinstance(self.fov_deg, bool) or not (isinstance(self.fov_deg, int | float)
                                                  and 0 < self.fov_deg < 180):
            raise ConfigError(f"control.fov_deg={self.fov_deg!r}: must lie in (0, 180) deg")
        if (isinstance(self.width, bool) or not isinstance(self.width, int | np.integer)
                or self.width < 2):
            raise ConfigError(f"control.width={self.width!r}: must be an integer >= 2")
        for name in ("model_a", "model_b"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ConfigError(f"control.{name}={v!r}: must be a finite number, m")
        if self.depth not in DEPTH_FIELDS:
            raise ConfigError(f"control.depth={self.depth!r}: expected one of {DEPTH_FIELDS}")
        if isinstance(self.hold_s, bool) or not (isinstance(self.hold_s, int | float)
                                                 and self.hold_s >= 0):
            raise ConfigError(f"control.hold_s={self.hold_s!r}: must be >= 0, s")
        if not (0 < self.min_distance_m <= self.max_distance_m):
            raise ConfigError(
                f"control.min_distance_m={self.min_distance_m!r}, max_distance_m="
                f"{self.max_distance_m!r}: need 0 < min <= max, m")
        if not (self.default_distance_m >= 0 and math.isfinite(self.default_distance_m)):
            raise ConfigError(
                f"control.default_distance_m={self.default_distance_m!r}: must be >= 0, m")


def pole_offset_m(offset_px, distance_m, *, fov_deg: float = 65.0, width: int = 128):
    """Signed lateral offset of the pole from the camera's axis, m (Algorithm 3).

    ``d·(l − w/2)·tan(φ/2)/(w/2)``: the pinhole back-projection of column ``l`` at depth ``d``.

    Examples
    --------
    >>> # l = 96 is 32 px right of centre; at 2 m: 2 * 32 * tan(32.5 deg) / 64 = 0.6371 m
    >>> round(float(pole_offset_m(96.0, 2.0)), 4)
    0.6371
    """
    half = width / 2
    return (np.asarray(distance_m, np.float64) * (np.asarray(offset_px, np.float64) - half)
            * math.tan(math.radians(fov_deg) / 2) / half)


def camera_offset_m(head_angle_rad, *, a: float = -0.124, b: float = -0.010):
    """The camera's lateral offset from the body's axis, Eq. 5: ``a·sin θ_head + b``, m."""
    return a * np.sin(np.asarray(head_angle_rad, np.float64)) + b


def decide(offset_px, distance_m, head_angle_rad=0.0, config: ControlConfig | None = None):
    """Algorithm 3's decision, vectorised (a pure function).

    Parameters
    ----------
    offset_px : float or (N,) ndarray
        The pole's column ``l``, px from the left edge.
    distance_m : float or (N,) ndarray
        Distance ``d``, m.
    head_angle_rad : float or (N,) ndarray
        Head angle θ_head, rad; NaN leaves the camera offset out.
    config : ControlConfig, optional

    Returns
    -------
    offset : float64 ndarray
        ``poleOffset + cameraOffset``, m; NaN where ``l`` or ``d`` is NaN.
    command : int8 ndarray
        −1 left (``offset < −ε``), +1 right (``offset > ε``), 0 otherwise (also for NaN).

    Examples
    --------
    >>> cfg = ControlConfig(model_a=0.0, model_b=0.0)
    >>> decide(np.array([32.0, 64.0, 96.0]), 2.0, 0.0, cfg)[1].tolist()
    [-1, 0, 1]
    """
    cfg = config if config is not None else ControlConfig()
    pole = pole_offset_m(offset_px, distance_m, fov_deg=cfg.fov_deg, width=cfg.width)
    cam = camera_offset_m(head_angle_rad, a=cfg.model_a, b=cfg.model_b)
    cam = np.where(np.isnan(cam), 0.0, cam)
    offset = np.asarray(pole + cam, np.float64)
    command = np.zeros(offset.shape, np.int8)
    command[offset > cfg.deadband_m] = 1
    command[offset < -cfg.deadband_m] = -1
    return offset, command


def control_inputs(poles: np.ndarray, depths: np.ndarray, head_t_us=None,
                   head_angle_rad=None) -> np.ndarray:
    """Join pole detections, their depths and the head angle into controller input rows.

    Parameters
    ----------
    poles : (N,) structured ndarray of :data:`~eventkit.pole.POLE_DTYPE`
    depths : (N,) structured ndarray of :data:`~eventkit.depth.DEPTH_DTYPE`
        One row per pole, same ``t``.
    head_t_us, head_angle_rad : (M,) ndarrays, optional
        Head-angle samples (µs, rad); each pole takes the last sample at or before its ``t``
        (NaN before the first). Omitted: NaN (no camera offset).

    Returns
    -------
    inputs : (N,) structured ndarray of :data:`CONTROL_INPUT_DTYPE`
    """
    if poles.shape != depths.shape or not np.array_equal(poles["t"], depths["t"]):
        raise EventkitError("control: poles and depths must have one row each, with equal t")
    out = np.empty(poles.size, CONTROL_INPUT_DTYPE)
    out["t"] = poles["t"]
    out["offset_px"] = poles["offset"]
    out["distance"] = depths["distance"]
    out["distance_robust"] = depths["distance_robust"]
    out["head_angle"] = np.nan
    if head_t_us is not None:
        ht = np.asarray(head_t_us, np.int64)
        ha = np.asarray(head_angle_rad, np.float64)
        if ht.shape != ha.shape or ht.ndim != 1:
            raise EventkitError("control: head times and angles must be 1-D of one length")
        check_monotonic(ht, where="control: head-angle samples")
        i = np.searchsorted(ht, poles["t"], side="right") - 1
        ok = i >= 0
        out["head_angle"][ok] = ha[i[ok]]
    return out


@dataclass
class ControlState:
    """Explicit state of :class:`Controller` (made by :meth:`Controller.reset`)."""

    last_t: int | None = None
    """Time of the last input row, µs."""
    depth_t: int | None = None
    """Time of the last valid distance, µs."""
    depth_m: float = math.nan
    """The last valid distance, m."""


class Controller:
    """Streaming turn decisions, one per pole detection with a usable distance.

    Parameters
    ----------
    config : ControlConfig, optional

    Notes
    -----
    Input rows are :data:`CONTROL_INPUT_DTYPE` (see :func:`control_inputs`). Where the chosen
    distance is NaN the last valid one is reused for up to ``hold_s``; beyond that, and where
    ``l`` is NaN, no row is emitted (the robot keeps its current command).

    Examples
    --------
    >>> rows = np.zeros(2, CONTROL_INPUT_DTYPE)
    >>> rows["t"] = [50_000, 100_000]
    >>> rows["offset_px"] = [96.0, 96.0]
    >>> rows["distance_robust"] = [2.0, np.nan]     # the second reuses 2.0 m (held)
    >>> out = Controller(ControlConfig(model_a=0.0, model_b=0.0)).process(rows)
    >>> out["command"].tolist(), [round(float(x), 4) for x in out["offset"]]
    ([1, 1], [0.6371, 0.6371])
    """

    def __init__(self, config: ControlConfig | None = None):
        self.config = config if config is not None else ControlConfig()
        self.reset()

    def reset(self) -> None:
        """Return to the state of a freshly built controller."""
        self.state = ControlState()

    def process(self, inputs: np.ndarray, until: int | None = None) -> np.ndarray:
        """Consume input rows; return the decisions.

        Parameters
        ----------
        inputs : (N,) structured ndarray of :data:`CONTROL_INPUT_DTYPE`
        until : int, optional
            Accepted for the stage protocol's uniformity; nothing is ever pending here.

        Returns
        -------
        decisions : (M,) structured ndarray of :data:`CONTROL_DTYPE`, M ≤ N
        """
        names = getattr(getattr(inputs, "dtype", None), "names", None) or ()
        missing = [f for f in CONTROL_INPUT_DTYPE.names if f not in names]
        if missing or inputs.ndim != 1:
            raise EventkitError(
                f"control: expected a 1-D structured array with fields "
                f"{CONTROL_INPUT_DTYPE.names} (see control_inputs), missing {missing}"
            )
        cfg = self.config
        st = self.state
        check_monotonic(inputs["t"], previous=st.last_t, where="control: inputs")
        field_name = "distance_robust" if cfg.depth == "robust" else "distance"
        hold_us = cfg.hold_s * 1e6
        n = inputs.size
        dist = np.empty(n)
        for i, (t, d) in enumerate(zip(inputs["t"].tolist(), inputs[field_name].tolist(),
                                       strict=True)):
            if math.isfinite(d):
                st.depth_t, st.depth_m = t, d
                dist[i] = d
            elif st.depth_t is not None and t - st.depth_t <= hold_us:
                dist[i] = st.depth_m
            else:
                dist[i] = cfg.default_distance_m or math.nan
            st.last_t = t
        dist = np.clip(dist, cfg.min_distance_m, cfg.max_distance_m)  # NaN stays NaN
        offset, command = decide(inputs["offset_px"], dist, inputs["head_angle"], cfg)
        ok = np.isfinite(offset)
        out = np.empty(int(ok.sum()), CONTROL_DTYPE)
        out["t"] = inputs["t"][ok]
        out["offset"] = offset[ok]
        out["command"] = command[ok]
        return out

    def finish(self) -> np.ndarray:
        """Nothing is pending: every row is decided in :meth:`process`."""
        return np.empty(0, CONTROL_DTYPE)
