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
``a`` and ``b`` must be fitted (:func:`eventkit.perception.headmotion.fit_camera_offset_model`)
with the
same head-angle definition and the same lateral sign as the controller receives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eventkit.camera import Camera, CameraBound, bearing_rad
from eventkit.config import check_bools, check_ints, check_numbers
from eventkit.errors import ConfigError, EventkitError
from eventkit.events import check_monotonic

CONTROL_DTYPE = np.dtype([("t", "<i8"), ("offset", "<f8"), ("command", "i1")])
"""dtype of a decision: ``t`` µs (the pole's), ``offset`` m (+ = target to the right),
``command`` int8 (−1 left, 0 straight, +1 right)."""

CONTROL_INPUT_DTYPE = np.dtype([("t", "<i8"), ("offset_px", "<f4"), ("distance", "<f8"),
                                ("distance_robust", "<f8"), ("head_angle", "<f8"),
                                ("head_angle_lag", "<f8")])
"""dtype of the controller's input, one row per pole detection: ``t`` µs, ``offset_px`` the
pole's column ``l`` (px), ``distance`` / ``distance_robust`` m (from
:data:`eventkit.perception.depth.DEPTH_DTYPE`), ``head_angle`` rad at ``t`` and ``head_angle_lag``
rad at
``t − model_lag_s`` (NaN: unknown). Build it with :func:`control_inputs`."""

DEPTH_FIELDS = ("robust", "paper")

RULES = ("timed", "paper")
"""Decision rules of :class:`Controller` (see the module's docstring)."""


@dataclass(frozen=True, kw_only=True)
class ControlConfig(CameraBound):
    """Parameters of :class:`Controller` and :func:`decide`.

    Examples
    --------
    >>> ControlConfig().deadband_m, ControlConfig().model_a
    (0.1, -0.124)
    """

    deadband_m: float = 0.10
    """ε, m: from straight, turn once the offset exceeds this (ours; the paper's
    ``offset == 0`` never happens with real numbers). With the yaw and camera offset
    compensated, the offset still wanders by 0.04–0.09 m (standard deviation, paper case 2:
    depth error, the model's 0.011 m residual, detection noise): 0.10 m keeps that from
    toggling the command, and a pole passed 0.10 m to the side is still reached (0.25 m)."""
    rule: str = "timed"
    """``"timed"`` (ours, default) or ``"paper"`` (Algorithm 3 row by row with the dead band);
    see the module's docstring."""
    period_s: float = 3.125
    """The gait's period, s (the recorder sets it from its calibration)."""
    settle_s: float = 6.0
    """Timed rule: after a turn, measurements count only once the robot has crawled straight
    this long, s (ours: the body takes ≈ 3 s to straighten, after which the head's mean
    heading needs a full gait period, 3.1 s, to be valid again)."""
    average_periods: int = 2
    """Timed rule: the offset decided on is the mean over this many gait periods, sliding
    (ours). The compensated offset still wanders by 0.04–0.09 m; a turn is started the first
    time the mean passes the dead band, so a one-period mean turned on its noise peaks:
    8 switches in paper case 2 where the pole needed 2; over two periods, 4 and 6
    (cases 1, 2). A turn's start waits 3 s longer for it."""
    turn_rate_deg_s: float = 2.7
    """Timed rule: how fast a turn command rotates the robot, deg/s (the recorder sets it
    from its calibration's turning crawl)."""
    max_turn_s: float = 10.0
    """Timed rule: the longest single turn, s (ours)."""
    yaw_compensation: bool = True
    """Measure the pole's offset across the body's mean heading, using the head angle
    (ours; False: the paper's ``d·tan β`` across the camera's axis)."""
    model_a: float = -0.124
    """Eq. 5 ``a``, m (paper, Sect. 6)."""
    model_b: float = -0.010
    """Eq. 5 ``b``, m (paper, Sect. 6)."""
    model_c: float = 0.0
    """Eq. 5's phase term ``c``, m (ours; 0 is the paper's Eq. 5; the recorder's calibration
    fits it, see :class:`eventkit.perception.headmotion.CameraOffsetModel`)."""
    model_lag_s: float = 0.78125
    """The phase term's lag, s (a quarter of the 0.32 Hz gait's period)."""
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
        for name in ("model_a", "model_b", "model_c"):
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
        check_numbers("control", self, ["settle_s", "model_lag_s"])
        check_ints("control", self, ["average_periods"], minimum=1)
        check_numbers("control", self, ["period_s", "turn_rate_deg_s", "max_turn_s"],
                      strict=True)
        if self.rule not in RULES:
            raise ConfigError(f"control.rule={self.rule!r}: expected one of {RULES}")
        check_bools("control", self, ["yaw_compensation"])


def pole_offset_m(offset_px, distance_m, head_angle_rad=0.0, *, fov_deg: float = 65.0,
                 width: int = 128, yaw_compensation: bool = False):
    """Signed lateral offset of the pole, m (Algorithm 3).

    Without ``yaw_compensation``: ``d·(l − cx)·tan(φ/2)/(w/2)``, the pinhole back-projection
    of column ``l`` at depth ``d`` across the camera's axis (the paper; ``cx = (w − 1)/2``, the
    axis in pixel-index coordinates, which the paper rounds to 64). With it: the offset across
    the body's mean heading, ``(d / cos β)·sin(β − θ_head)``, ``β`` the pole's bearing in the
    image (+ right) and ``θ_head`` the head's yaw from the mean heading (+ left; NaN: 0).

    Examples
    --------
    >>> # l = 96 is 32.5 px right of the axis; at 2 m: 2 * 32.5 * tan(32.5 deg) / 64 = 0.647 m
    >>> round(float(pole_offset_m(96.0, 2.0)), 4)
    0.647
    >>> # the head yawed 10 deg right sees a pole dead ahead of the body 10 deg to its left
    >>> f = 64 / np.tan(np.radians(32.5))
    >>> bool(abs(pole_offset_m(63.5 - f * np.tan(np.radians(10)), 2.0, -np.radians(10),
    ...                        yaw_compensation=True)) < 1e-9)
    True
    """
    d = np.asarray(distance_m, np.float64)
    beta = bearing_rad(offset_px, fov_deg=fov_deg, width=width)
    if not yaw_compensation:
        return d * np.tan(beta)
    head = np.asarray(head_angle_rad, np.float64)
    head = np.where(np.isfinite(head), head, 0.0)
    return d / np.cos(beta) * np.sin(beta - head)


def camera_offset_m(head_angle_rad, head_angle_lag_rad=0.0, *, a: float = -0.124,
                    b: float = -0.010, c: float = 0.0):
    """The camera's lateral offset from the body's axis, Eq. 5 with the phase term:
    ``a·sin θ(t) + c·sin θ(t − lag) + b``, m (NaN where an angle it needs is NaN)."""
    lag = np.asarray(head_angle_lag_rad, np.float64)
    lag_term = np.where(np.isfinite(lag), c * np.sin(lag), np.nan) if c else 0.0
    return a * np.sin(np.asarray(head_angle_rad, np.float64)) + b + lag_term


def offset_m(offset_px, distance_m, head_angle_rad=0.0, head_angle_lag_rad=0.0,
             config: ControlConfig | None = None):
    """``poleOffset + cameraOffset``, m, vectorised; NaN where ``l`` or ``d`` is NaN (an
    unknown head angle leaves the camera offset out)."""
    cfg = config if config is not None else ControlConfig()
    pole = pole_offset_m(offset_px, distance_m, head_angle_rad, fov_deg=cfg.camera.fov_deg,
                         width=cfg.camera.width, yaw_compensation=cfg.yaw_compensation)
    cam = camera_offset_m(head_angle_rad, head_angle_lag_rad, a=cfg.model_a, b=cfg.model_b,
                          c=cfg.model_c)
    return np.asarray(pole + np.where(np.isnan(cam), 0.0, cam), np.float64)


def decide(offset_px, distance_m, head_angle_rad=0.0, config: ControlConfig | None = None,
           head_angle_lag_rad=0.0):
    """Algorithm 3's decision with a dead band, row by row without memory (a pure function).

    :class:`Controller` adds the low-pass, the hysteresis and the dwell time.

    Parameters
    ----------
    offset_px : float or (N,) ndarray
        The pole's column ``l``, px from the left edge.
    distance_m : float or (N,) ndarray
        Distance ``d``, m.
    head_angle_rad : float or (N,) ndarray
        Head angle θ_head, rad; NaN leaves the camera offset out.
    config : ControlConfig, optional
    head_angle_lag_rad : float or (N,) ndarray
        Head angle ``model_lag_s`` earlier, rad (the phase term).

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
    offset = offset_m(offset_px, distance_m, head_angle_rad, head_angle_lag_rad, cfg)
    command = np.zeros(offset.shape, np.int8)
    command[offset > cfg.deadband_m] = 1
    command[offset < -cfg.deadband_m] = -1
    return offset, command


def control_inputs(poles: np.ndarray, depths: np.ndarray, head_t_us=None,
                   head_angle_rad=None, lag_us: int = 0) -> np.ndarray:
    """Join pole detections, their depths and the head angle into controller input rows.

    Parameters
    ----------
    poles : (N,) structured ndarray of :data:`~eventkit.perception.pole.detector.POLE_DTYPE`
    depths : (N,) structured ndarray of :data:`~eventkit.perception.depth.DEPTH_DTYPE`
        One row per pole, same ``t``.
    head_t_us, head_angle_rad : (M,) ndarrays, optional
        Head-angle samples (µs, rad); each pole takes the last sample at or before its ``t``
        (NaN before the first), and at or before ``t − lag_us`` for ``head_angle_lag``.
        Omitted: NaN (no camera offset).
    lag_us : int
        The phase term's lag, µs (:attr:`ControlConfig.model_lag_s`).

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
    out["head_angle"] = out["head_angle_lag"] = np.nan
    if head_t_us is not None:
        ht = np.asarray(head_t_us, np.int64)
        ha = np.asarray(head_angle_rad, np.float64)
        if ht.shape != ha.shape or ht.ndim != 1:
            raise EventkitError("control: head times and angles must be 1-D of one length")
        check_monotonic(ht, where="control: head-angle samples")
        for name, at in (("head_angle", poles["t"]), ("head_angle_lag", poles["t"] - lag_us)):
            i = np.searchsorted(ht, at, side="right") - 1
            ok = i >= 0
            out[name][ok] = ha[i[ok]]
    return out


class HeadHistory:
    """The recent head-angle samples, for the phase term's look-back.

    Samples arrive in chunks that may repeat the previous chunk's last sample (the closed
    loop re-sends it); those already held are skipped, so online and replay hold the same
    samples. Samples older than ``keep_us`` before the newest are dropped.

    Examples
    --------
    >>> h = HeadHistory(keep_us=100)
    >>> h.extend([0, 10, 20], [0.1, 0.2, 0.3]); h.extend([20, 30, 200], [0.3, 0.4, 0.5])
    >>> h.t.tolist(), h.angle.tolist()
    ([200], [0.5])
    """

    def __init__(self, keep_us: int = 5_000_000):
        self.keep_us = int(keep_us)
        self.t = np.empty(0, np.int64)
        self.angle = np.empty(0, np.float64)

    def extend(self, t_us, angle_rad) -> None:
        """Append samples (µs, rad), in time order."""
        if t_us is None:
            return
        t = np.asarray(t_us, np.int64)
        a = np.asarray(angle_rad, np.float64)
        if t.shape != a.shape or t.ndim != 1:
            raise EventkitError("control: head times and angles must be 1-D of one length")
        if self.t.size:
            new = t > self.t[-1]
            t, a = t[new], a[new]
        if not t.size:
            return
        t_all = np.concatenate([self.t, t])
        keep = t_all >= t_all[-1] - self.keep_us
        self.t, self.angle = t_all[keep], np.concatenate([self.angle, a])[keep]


@dataclass
class ControlState:
    """Explicit state of :class:`Controller` (made by :meth:`Controller.reset`)."""

    last_t: int | None = None
    """Time of the last input row, µs."""
    depth_t: int | None = None
    """Time of the last valid distance, µs."""
    depth_m: float = math.nan
    """The last valid distance, m."""
    command: int = 0
    """The command in force (the robot starts straight)."""
    straight_since: int | None = None
    """Timed rule: when the robot last went straight, µs."""
    turn_end: int = 0
    """Timed rule: when the current turn ends, µs."""
    samples: list = field(default_factory=list)
    """Timed rule: (t µs, offset m, distance m) of the rows in the averaging period."""


class Controller:
    """Streaming turn decisions, one per pole detection with a usable distance.

    Parameters
    ----------
    config : ControlConfig, optional
    camera : Camera, optional
        The sensor (its field of view and width give the pole's bearing; by default the
        config's, the DVS128).

    Notes
    -----
    Input rows are :data:`CONTROL_INPUT_DTYPE` (see :func:`control_inputs`). Where the chosen
    distance is NaN the last valid one is reused for up to ``hold_s``; beyond that
    ``default_distance_m`` stands in (0: no row, the robot keeps its command), and where ``l``
    is NaN no row is emitted. A row's ``offset`` is the low-passed offset its command was
    computed from (its own, not averaged).

    Examples
    --------
    >>> rows = np.zeros(2, CONTROL_INPUT_DTYPE)
    >>> rows["t"] = [50_000, 100_000]
    >>> rows["offset_px"] = [96.0, 96.0]
    >>> rows["distance_robust"] = [2.0, np.nan]     # the second reuses 2.0 m (held)
    >>> cfg = ControlConfig(model_a=0.0, model_b=0.0, rule="paper")
    >>> out = Controller(cfg).process(rows)
    >>> out["command"].tolist(), [round(float(x), 4) for x in out["offset"]]
    ([1, 1], [0.647, 0.647])
    """

    def __init__(self, config: ControlConfig | None = None, *, camera: Camera | None = None):
        self.config = (config if config is not None else ControlConfig()).on(camera)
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
            The stream is complete before this time (µs): with the timed rule, a turn whose
            time is up by then ends now, with a row of its own.

        Returns
        -------
        decisions : (M,) structured ndarray of :data:`CONTROL_DTYPE`
            One row per input with a finite offset, plus, with the timed rule, a row
            ``(turn_end, NaN, 0)`` where a turn ended.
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
        dist = self._distances(inputs)
        offset = offset_m(inputs["offset_px"], dist, inputs["head_angle"],
                          inputs["head_angle_lag"], cfg)
        rows = []
        for t, o, d in zip(inputs["t"].tolist(), offset.tolist(), dist.tolist(), strict=True):
            if cfg.rule == "timed":
                rows += self._end_turn(t)
            if math.isfinite(o):
                command = self._timed(t, o, d) if cfg.rule == "timed" else self._paper(o)
                rows.append((t, o, command))
        if until is not None and cfg.rule == "timed":
            rows += self._end_turn(int(until))
        return np.array(rows, dtype=CONTROL_DTYPE)

    def _end_turn(self, now: int) -> list:
        """A turn whose time is up by ``now`` ends at its own end time, with or without a
        detection then: the row ``(turn_end, NaN, 0)``. Ending it at the next detection
        instead would let a robot that lost sight of the pole turn on forever."""
        st = self.state
        if st.command == 0 or now <= st.turn_end:
            return []
        st.command, st.straight_since, st.samples = 0, st.turn_end, []
        return [(st.turn_end, math.nan, 0)]

    def _paper(self, offset: float) -> int:
        eps = self.config.deadband_m
        return 1 if offset > eps else (-1 if offset < -eps else 0)

    def _timed(self, t: int, offset: float, distance: float) -> int:
        """The timed rule for one row with a finite offset: the command in force after it."""
        cfg = self.config
        st = self.state
        if st.straight_since is None:
            st.straight_since = t  # the robot starts straight
        if st.command != 0:
            return st.command  # _end_turn has ended it if its time is up
        if (t - st.straight_since) * 1e-6 < cfg.settle_s:
            return 0
        period_us = cfg.period_s * 1e6 * cfg.average_periods
        st.samples = [s for s in st.samples if s[0] > t - period_us] + [(t, offset, distance)]
        if (t - st.samples[0][0]) < 0.8 * period_us:
            return 0
        mean = float(np.mean([s[1] for s in st.samples]))
        if abs(mean) <= cfg.deadband_m:
            return 0
        d = float(np.median([s[2] for s in st.samples]))
        angle = math.degrees(math.atan2(abs(mean), d))  # the heading change that faces it
        st.command = 1 if mean > 0 else -1
        st.turn_end = t + int(min(angle / cfg.turn_rate_deg_s, cfg.max_turn_s) * 1e6)
        st.samples = []
        return st.command

    def _distances(self, inputs: np.ndarray) -> np.ndarray:
        cfg = self.config
        st = self.state
        field_name = "distance_robust" if cfg.depth == "robust" else "distance"
        hold_us = cfg.hold_s * 1e6
        dist = np.empty(inputs.size)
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
        return np.clip(dist, cfg.min_distance_m, cfg.max_distance_m)  # NaN stays NaN

    def finish(self) -> np.ndarray:
        """Nothing is pending: every row is decided in :meth:`process`."""
        return np.empty(0, CONTROL_DTYPE)
