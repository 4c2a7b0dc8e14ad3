"""Pole detection from Hough line spikes (Algorithm 2 of the paper, and a robust variant).

A pole is two nearly parallel lines of opposite polarity: when the camera moves sideways, one
edge of a dark pole turns pixels darker (OFF), the other brighter (ON). Per time slot
(default 50 ms) the :class:`PoleDetector` looks at the Hough network's output spikes
(:data:`eventkit.events.SPIKE_DTYPE`) and emits at most one pole ``P(t, θ, w, l)``
(:data:`POLE_DTYPE`).

Notes
-----
Hough convention (paper, Eq. 1): a line is ``x·sinθ + y·cosθ = ρ`` with ``θ`` in degrees,
0…179, and ``ρ`` in px; ``θ = 90`` is the vertical line ``x = ρ``, ``θ = 0`` the horizontal
line ``y = ρ``. Pixel origin at the top-left, ``x`` to the right, ``y`` down; columns are pixel
indices as the events carry them. The column of a line at row ``y`` is
``(ρ − y·cosθ) / sinθ``.

Angle wrap: ``θ = 1°`` and ``θ = 179°`` describe lines 2° apart, but their normals
``(sinθ, cosθ)`` point nearly opposite ways, so the same ``ρ`` means opposite sides of the
origin. The paper method therefore compares such a pair after re-expressing the second line
as ``(θ − 180°, −ρ)``: the angle difference is taken modulo 180° and the width is then
``|ρ₁ + ρ₂|``. The robust method only considers poles within ``max_tilt_deg`` of vertical,
where no wrap occurs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eventkit.camera import Camera
from eventkit.config import check_bools, check_ints, check_numbers
from eventkit.errors import ConfigError, EventkitError
from eventkit.events import check_monotonic
from eventkit.lines import LINE_DTYPE, cluster_lines, extract_lines, line_column  # noqa: F401
from eventkit.pole_robust import Track, event_columns
from eventkit.pole_target import robust_pole, robust_pole_fast
from eventkit.slots import advance, check_not_before, slot_runs

POLE_DTYPE = np.dtype([("t", "<i8"), ("theta", "<f4"), ("width", "<f4"), ("offset", "<f4"),
                       ("edges", "u1")])
"""dtype of a pole detection: ``t`` µs (int64, end of the time slot, exclusive), ``theta``
deg (float32, Hough angle of the centre line, 90 = vertical), ``width`` px (float32, distance
between the two edges, perpendicular to them), ``offset`` px (float32, ``l``: the centre
line's column at the reference row, from the left edge), ``edges`` (uint8: 2 when both edges
were measured in the slot; 1 when only one was in view and ``width`` is the track's, the
robust method's one-edge mode; 0 when neither was seen and the robust method's track
predicted the pole, see :attr:`PoleConfig.coast_slots`)."""

METHODS = ("paper", "robust")

_SPIKE_FIELDS = ("t", "theta", "rho", "polarity")


@dataclass(frozen=True, kw_only=True)
class PoleConfig:
    """Parameters of :class:`PoleDetector`.

    Examples
    --------
    >>> PoleConfig().slot_ms, PoleConfig(method="paper").method
    (50.0, 'paper')
    """

    slot_ms: float = 50.0
    """Time slot, ms (paper, Sect. 6: one V-REP simulation step of 50 ms)."""
    max_dtheta_deg: float = 5.0
    """Largest angle difference of the two edges, deg (paper, Sect. 4.2: "parallel or the
    difference of the angle is tiny"; we fix 5°, docs/design.md)."""
    min_width_px: float = 2.0
    """Smallest accepted width, px (ours: default 2 px; the paper says only "minimum")."""
    method: str = "robust"
    """``"paper"`` (Algorithm 2 as worded) or ``"robust"`` (ours); robust is the default
    because it measured better on synthetic and real data (docs/algorithms.md)."""
    row: float = 64.0
    """Image row at which the column ``l`` is measured, px (paper, Algorithm 3: ``l − 64``)."""
    sensor_width: int = 128
    """Sensor width, px (DVS128); robust method: the pole's centre must lie inside."""
    sensor_height: int = 128
    """Sensor height, px (DVS128)."""
    # --- robust method -------------------------------------------------------------------
    cluster_dtheta_deg: int = 3
    """Robust: half-width in θ of a line cluster, deg (ours; the SNN's ±3° inhibition)."""
    cluster_drho_px: int = 3
    """Robust: half-width in ρ of a line cluster, px (ours; the SNN's ±3 px inhibition)."""
    min_support: int = 2
    """Robust: fewest spikes for a line cluster (ours; one spike is often noise)."""
    max_lines: int = 8
    """Robust: most line clusters extracted per polarity and slot (ours)."""
    max_width_px: float | None = None
    """Robust: largest plausible width, px; None: the sensor's width less 2 px (ours; a
    pole next to the lens fills the view, and the robot reaches it at widths of 40–90 px)."""
    max_tilt_deg: float = 45.0
    """Robust: largest tilt of the pole from vertical, deg (ours; a pole stands upright and
    the head's roll stays well below this)."""
    gate_column_px: float = 10.0
    """Robust: a pair is consistent with the track if its column lies within this of the
    track's prediction, px, times √(slots since the last report) (ours)."""
    track_preference: float = 0.5
    """Robust: a pair consistent with the track wins over a stronger one if it has at least
    this share of the strongest pair's support (ours; clutter flickers, the pole stays)."""
    replace_ratio: float = 0.5
    """Robust: a pair inconsistent with a live track replaces it only with at least this
    share of the track's last support (ours; when the pole's edge leaves the view, a weak
    line elsewhere would otherwise pair with the edge still in view)."""
    track_timeout_slots: int = 10
    """Robust: slots without a report after which the track is dropped (ours; 0.5 s)."""
    width_noise_px: float = 0.8
    """Robust: standard deviation of one slot's width measurement, px (ours; measured on the
    paper cases: the interquartile range of the per-slot width error is 0.5–0.7 px)."""
    width_process: float = 0.01
    """Robust: relative change of the width per slot that the width filter allows, as a
    random-walk rate (ours; a near pole's width swings ±50 % over a gait period)."""
    single_edge: bool = True
    """Robust: report the pole from one edge and the track's width (``edges = 1``) when the
    other edge is out of view (ours)."""
    coast_slots: int = 2
    """Robust: a track that has reported at least ``COAST_MIN_HITS`` pairs is reported from
    its prediction (``edges = 0``) for up to this many slots in which neither a consistent
    pair nor a visible edge is seen, while both predicted edges lie in view (ours; where the
    head's swing turns, the pole stands still in the image and sends too few events for a
    line: 55 of case 1's 111 missed slots; the prediction's error one slot into such a
    pause is a fraction of a px). 0 disables."""
    single_edge_margin_px: float = 8.0
    """Robust: the track must place the other edge at least this far outside the sensor
    for the one-edge mode, px (ours)."""
    drift_prior_px_s: float = 300.0
    """Robust: prior standard deviation of the pole's image speed, px/s, toward which the
    measured drift is shrunk when few spikes span little time (ours; the real pen sweeps
    reach ≈ 300 px/s, the simulated head yaw ≈ 100 px/s near the pole)."""
    max_accel_px_s2: float = 1500.0
    """Robust: a continuing track's reported drift stays within this acceleration of its
    last velocity, px/s² (ours; where a sweep reverses, a slot holds a handful of spikes per
    line whose ±3 px scatter can measure thousands of px/s: on the synthetic sine sweeps,
    13 % of moving slots were then 3–23 px off. A hand-held pen reaching 300 px/s in 0.3 s
    accelerates at ≈ 1000–1600 px/s²; 800 lags such sweeps, 1500 keeps them, measured in
    ``pipelines.pole_comparison``)."""
    merge_moving: bool = True
    """Robust: join the pieces of a fast-moving line that the cluster window cut apart
    (:func:`eventkit.lines.merge_moving`; ours: at 250 px/s an edge crosses 12 px in a slot,
    twice the window)."""
    refine_events: bool = True
    """Robust: refit the chosen pair's edges to the slot's events when the detector is given
    them (:func:`eventkit.pole_refine.refine_pair`; ours)."""
    refine_window_px: float = 2.5
    """Robust: events within this of an edge's predicted column count for its fit, px."""
    refine_inner_frac: float = 0.25
    """Robust: the width's final fit takes each edge's events up to this share of the width
    inside the pole (ours; measured on paper case 1's recording, median width error at
    2–2.5 m: −0.41 px with the symmetric window, −0.10 px with 0.25, 0.15 overshoots on
    synthetic edges that have no face events)."""
    refine_min_events: int = 10
    """Robust: fewest events per edge for the refit; fewer keep the network's edges."""
    drift_correction: bool = True
    """Robust: measure the width at one instant, using the edges' common drift over the slot
    (ours; the pole moves several px per slot)."""
    column_at_slot_end: bool = True
    """Robust: report the column at the slot's end (its ``t``) rather than its mid (ours)."""
    # --- target identity (eventkit.pole_target) ------------------------------------------
    acquire_min_share: float = 0.5
    """Robust, first lock: a pair is pole-like with at least this share of the strongest
    pair's support (ours; docs/algorithms.md, "Target identity")."""
    acquire_extent_share: float = 1.0
    """Robust, first lock: of the pole-like pairs, those whose weaker edge covers at least
    this share of the tallest one's image rows compete, nearest the centre first (ours: a
    pole spans the view; a box or a short cylinder behind it does not)."""
    confirm_by_acquisition: bool = True
    """Robust: a tentative track is confirmed only by pairs the first-lock rule picks
    (ours); otherwise by any pair consistent with it."""
    weak_edge: bool = False
    """Robust: measure a locked target from one edge and its width when the other edge,
    in view, makes no line (ours)."""
    confirm_hits: int = 5
    """Robust: pairs a track must report before it is the target and keeps its identity
    (ours; a quarter of a second of consistent pairs)."""
    memory_s: float = 4.0
    """Robust: how long a target that is lost (nothing for ``track_timeout_slots``) keeps
    its identity, s; meanwhile only a pair where it was last seen re-acquires it (ours:
    longer than the head swing's half period, 1.6 s, and a turn)."""
    reacquire_gate_px: float = 10.0
    """Robust: column gate around a lost target's last column, px (ours: the swing moves
    the pole by up to ±38 px, but it comes back where it left)."""
    reacquire_width_frac: float = 0.25
    """Robust: width gate for a lost target, a share of its width (ours: over ``memory_s``
    the approach widens a pole at 0.5 m by up to 30 %)."""
    weak_edge_gate_px: float = 3.0
    """Robust: a locked target with both edges in view but no pair is measured from one
    edge when a line lies this close to one predicted edge, px (ours; the network's ±3 px
    inhibition)."""

    def __post_init__(self) -> None:
        check_numbers("pole", self, [
            "slot_ms", "max_dtheta_deg", "min_width_px", "row", "max_tilt_deg",
            "gate_column_px", "track_preference", "width_noise_px", "width_process",
            "single_edge_margin_px", "drift_prior_px_s", "replace_ratio", "max_accel_px_s2",
            "refine_window_px", "refine_inner_frac", "acquire_min_share",
            "acquire_extent_share", "memory_s", "reacquire_gate_px", "reacquire_width_frac",
            "weak_edge_gate_px"], minimum=None)
        check_bools("pole", self, ["drift_correction", "column_at_slot_end", "single_edge",
                                   "merge_moving", "refine_events", "confirm_by_acquisition",
                                   "weak_edge"])
        check_numbers("pole", self, ["slot_ms"], strict=True)
        if round(self.slot_ms * 1000) < 1:
            raise ConfigError(f"pole.slot_ms={self.slot_ms!r}: must be at least 0.001 ms")
        if not (0 <= self.max_dtheta_deg < 90):
            raise ConfigError(
                f"pole.max_dtheta_deg={self.max_dtheta_deg!r}: must lie in [0, 90) degrees"
            )
        if not (self.min_width_px >= 0 and math.isfinite(self.min_width_px)):
            raise ConfigError(f"pole.min_width_px={self.min_width_px!r}: must be >= 0")
        if self.method not in METHODS:
            raise ConfigError(f"pole.method={self.method!r}: expected one of {METHODS}")
        if not math.isfinite(self.row):
            raise ConfigError(f"pole.row={self.row!r}: must be a finite row, px")
        check_ints("pole", self, ["sensor_width", "sensor_height", "min_support", "max_lines",
                                  "track_timeout_slots", "refine_min_events", "confirm_hits"],
                   minimum=1)
        check_ints("pole", self, ["cluster_dtheta_deg", "cluster_drho_px", "coast_slots"])
        if self.max_width_px is not None and (
                isinstance(self.max_width_px, bool)
                or not isinstance(self.max_width_px, int | float | np.number)):
            raise ConfigError(f"pole.max_width_px={self.max_width_px!r}: must be a number")
        if not self.width_limit_px > self.min_width_px:
            raise ConfigError(
                f"pole.max_width_px={self.max_width_px!r}: must exceed min_width_px="
                f"{self.min_width_px!r}"
            )
        if not (0 < self.max_tilt_deg <= 80):
            raise ConfigError(f"pole.max_tilt_deg={self.max_tilt_deg!r}: must lie in (0, 80]")
        check_numbers("pole", self, ["gate_column_px", "width_noise_px", "width_process",
                                     "max_accel_px_s2",
                                     "drift_prior_px_s", "refine_window_px"], strict=True)
        check_numbers("pole", self, ["single_edge_margin_px", "refine_inner_frac", "memory_s",
                                     "reacquire_gate_px", "reacquire_width_frac",
                                     "weak_edge_gate_px"])
        for name in ("track_preference", "replace_ratio", "acquire_min_share",
                     "acquire_extent_share"):
            if not (0 <= getattr(self, name) <= 1):
                raise ConfigError(f"pole.{name}={getattr(self, name)!r}: must lie in [0, 1]")

    @property
    def width_limit_px(self) -> float:
        """The largest width the robust method accepts, px (see :attr:`max_width_px`)."""
        return float(self.sensor_width - 2 if self.max_width_px is None else self.max_width_px)

    @property
    def memory_slots(self) -> int:
        """:attr:`memory_s` in slots (at least ``track_timeout_slots``)."""
        return max(self.track_timeout_slots, int(round(self.memory_s * 1000 / self.slot_ms)))

    @property
    def slot_us(self) -> int:
        """The time slot in integer µs."""
        return int(round(self.slot_ms * 1000))

    @classmethod
    def for_camera(cls, camera: Camera, **kwargs) -> PoleConfig:
        """A config for ``camera``'s sensor size, the reference row at its centre row."""
        kwargs.setdefault("row", camera.height / 2)
        return cls(sensor_width=camera.width, sensor_height=camera.height, **kwargs)


def check_spikes(spikes: np.ndarray, where: str) -> None:
    """Raise :class:`EventkitError` unless ``spikes`` is a 1-D array with the spike fields."""
    names = getattr(getattr(spikes, "dtype", None), "names", None) or ()
    missing = [f for f in _SPIKE_FIELDS if f not in names]
    if missing or spikes.ndim != 1:
        raise EventkitError(
            f"{where}: expected a 1-D structured array with fields {_SPIKE_FIELDS} "
            f"(eventkit.events.SPIKE_DTYPE), got dtype {getattr(spikes, 'dtype', None)}"
        )
    th = spikes["theta"]
    if th.size and (th.min() < 0 or th.max() > 179):
        raise EventkitError(f"{where}: theta must lie in 0..179 deg, got {th.min()}..{th.max()}")


# --------------------------------------------------------------------------------------
# The paper's rule
# --------------------------------------------------------------------------------------


def paper_pole(theta, rho, polarity, *, max_dtheta_deg=5.0, min_width_px=2.0, row=64.0):
    """Algorithm 2's pole among one slot's spikes, exactly as the paper words it.

    Among all pairs of spikes of opposite polarity whose angles differ by at most
    ``max_dtheta_deg`` (modulo 180°), take the pair with the smallest ``|Δρ|`` that is at
    least ``min_width_px``.

    Parameters
    ----------
    theta : (N,) int ndarray
        Spike angles, deg, 0…179.
    rho : (N,) int ndarray
        Spike distances, px.
    polarity : (N,) int ndarray
        ±1.
    max_dtheta_deg, min_width_px, row : float
        See :class:`PoleConfig`.

    Returns
    -------
    pole : tuple (theta, width, offset) of floats, or None
        ``theta`` the mean angle (deg, in [0, 180)), ``width = |Δρ|`` (px), ``offset`` the
        centre line's column at ``row`` (px; NaN for a horizontal centre line).

    Notes
    -----
    Ties (integer ``ρ`` makes them common) go to the smaller ``|Δθ|``, then to the most recent
    pair: the larger index of its later spike, then of its earlier one. For a pair across the
    wrap (``|θ₁ − θ₂| > 90``) the second line is taken as ``(θ₂ ∓ 180, −ρ₂)``.

    Examples
    --------
    >>> th, w, l = paper_pole(np.array([90, 90, 90]), np.array([40, 41, 50]),
    ...                       np.array([1, -1, -1]))     # pairs 40 (ON) with 50 (OFF)
    >>> th, w, round(l, 9)
    (90.0, 10.0, 45.0)
    """
    theta = np.asarray(theta, np.int64)
    rho = np.asarray(rho, np.int64)
    polarity = np.asarray(polarity)
    ip = np.flatnonzero(polarity > 0)
    im = np.flatnonzero(polarity < 0)
    if ip.size == 0 or im.size == 0:
        return None
    best = None  # (drho, |dtheta|, -later, -earlier, i, j, theta_j', rho_j')
    # Pairs are examined in blocks of positive spikes to bound memory.
    block = max(1, 200_000 // im.size)
    tm, rm = theta[im], rho[im]
    for start in range(0, ip.size, block):
        i = ip[start:start + block, None]
        ti, ri = theta[i], rho[i]
        dth = ti - tm[None, :]
        wrap = np.abs(dth) > 90
        sign = np.sign(dth)
        tj = np.where(wrap, tm[None, :] + 180 * sign, tm[None, :])
        rj = np.where(wrap, -rm[None, :], rm[None, :])
        adth = np.abs(ti - tj)
        drho = np.abs(ri - rj)
        ok = (adth <= max_dtheta_deg) & (drho >= min_width_px)
        if not ok.any():
            continue
        a, b = np.nonzero(ok)
        ii = ip[start + a]
        jj = im[b]
        later = np.maximum(ii, jj)
        earlier = np.minimum(ii, jj)
        keys = (-earlier, -later, adth[a, b], drho[a, b])
        k = np.lexsort(keys)[0]
        cand = (int(drho[a[k], b[k]]), int(adth[a[k], b[k]]), -int(later[k]),
                -int(earlier[k]), int(ii[k]), int(tj[a[k], b[k]]), int(rj[a[k], b[k]]))
        if best is None or cand[:4] < best[:4]:
            best = cand
    if best is None:
        return None
    drho, _, _, _, i, tj, rj = best
    tc = (theta[i] + tj) / 2.0
    rc = (rho[i] + rj) / 2.0
    if tc < 0:
        tc, rc = tc + 180.0, -rc
    elif tc >= 180:
        tc, rc = tc - 180.0, -rc
    return float(tc), float(drho), float(line_column(tc, rc, row))


# --------------------------------------------------------------------------------------
# The streaming stage
# --------------------------------------------------------------------------------------


@dataclass
class PoleState:
    """Explicit state of :class:`PoleDetector` (made by :meth:`PoleDetector.reset`)."""

    slot: int | None = None
    """Index of the open slot (``t // slot_us``), or None before the first spike."""
    pending: list = field(default_factory=list)
    """Copies of the open slot's spikes, in arrival order."""
    last_t: int | None = None
    """Timestamp of the last spike received, µs."""
    complete_until: int | None = None
    """The stream is complete before this time, µs (from ``process(..., until=...)``)."""
    track: Track | None = None
    """Robust method: the pole's track across slots."""
    events: list = field(default_factory=list)
    """Copies of the events not yet used by a closed slot (robust method's refinement)."""


class PoleDetector:
    """Streaming pole detector: one pole per time slot at most (Algorithm 2).

    Parameters
    ----------
    config : PoleConfig, optional
    reference : bool, optional
        Run the robust method's plain NumPy/Python reference (:func:`robust_pole`) rather
        than its kernels (:func:`eventkit.pole_robust.robust_pole_fast`); the poles are the
        same, bit for bit. For tests.

    Notes
    -----
    Slot ``k`` holds the spikes with ``k·slot ≤ t < (k+1)·slot`` (µs); its pole carries
    ``t = (k+1)·slot``. A slot is closed when a spike of a later slot arrives, when
    ``process(spikes, until=u)`` says that no spike earlier than ``u`` is still to come
    (slots ending at or before ``u``), or at :meth:`finish`. Slots without a pole emit
    nothing. Spikes must come in time order.

    Examples
    --------
    >>> from eventkit.events import SPIKE_DTYPE
    >>> sp = np.array([(1000, 90, 40, 1), (2000, 90, 50, -1)], dtype=SPIKE_DTYPE)
    >>> det = PoleDetector(PoleConfig(method="paper"))
    >>> det.process(sp).size, det.finish().tolist()
    (0, [(50000, 90.0, 10.0, 45.0, 2)])
    """

    def __init__(self, config: PoleConfig | None = None, *, reference: bool = False):
        self.config = config if config is not None else PoleConfig()
        self.reference = reference
        self.reset()

    def reset(self) -> None:
        """Return to the state of a freshly built detector."""
        self.state = PoleState()

    def process(self, spikes: np.ndarray, until: int | None = None,
                events: np.ndarray | None = None) -> np.ndarray:
        """Consume spikes; return the poles of the slots this closes.

        Parameters
        ----------
        spikes : (N,) structured ndarray of :data:`~eventkit.events.SPIKE_DTYPE`
            Time-ordered spikes (``t`` µs, ``theta`` deg, ``rho`` px, ``polarity`` ±1).
        until : int, optional
            The stream is complete before this time (µs): slots ending at or before it are
            closed now.
        events : (M,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`, optional
            The events the spikes came from, in time order (each event given once, with or
            before the spikes of its slot): the robust method refits its edges to them
            (``refine_events``). Without events the network's edges stand.

        Returns
        -------
        poles : (M,) structured ndarray of :data:`POLE_DTYPE`
        """
        check_spikes(spikes, "pole")
        st = self.state
        t = spikes["t"]
        check_monotonic(t, previous=st.last_t, where="pole: spikes")
        check_not_before(t, st.complete_until, "pole: spike")
        if events is not None and events.size and self.config.method == "robust":
            st.events.append(events[["t", "x", "y", "p"]])  # copied by _own if still held
        out = []
        for kk, a, b in self._runs(t):
            if st.pending and kk != st.slot:
                out.append(self._close())
            st.slot = kk
            st.pending.append(spikes[a:b])
        if t.size:
            st.last_t = int(t[-1])
        if until is not None:
            st.complete_until = advance(st.complete_until, until)
            if st.slot is not None and st.pending and (
                    (st.slot + 1) * self.config.slot_us <= int(until)):
                out.append(self._close())
        self._drop_old_events()
        self._own()
        return _stack(out)

    def _runs(self, t: np.ndarray):
        """:func:`slot_runs` of the time-ordered ``t``, at once for one slot (the usual
        chunk: a replay window or a control step)."""
        slot_us = self.config.slot_us
        if t.size and int(t[0]) // slot_us == int(t[-1]) // slot_us:
            return ((int(t[0]) // slot_us, 0, t.size),)
        return slot_runs(t, slot_us)

    def _own(self) -> None:
        """Copy the views of this call's input that the state still holds: the caller may
        reuse its arrays, and the slots closed in the call needed no copy."""
        st = self.state
        st.pending = [p if p.base is None else p.copy() for p in st.pending]
        st.events = [e if e.base is None else e.copy() for e in st.events]

    def _drop_old_events(self) -> None:
        """Keep only events that a slot still to be closed can use (bounded memory)."""
        st = self.state
        if not st.events:
            return
        slot_us = self.config.slot_us
        if st.pending:
            keep = st.slot * slot_us
        else:
            known = [v for v in (st.last_t, st.complete_until) if v is not None]
            keep = max(known) // slot_us * slot_us if known else None
        if keep is None:
            return
        st.events = _joined(st.events)
        ev = st.events[0]
        if ev.size and ev["t"][0] < keep:
            st.events = [ev[np.searchsorted(ev["t"], keep):]]

    def finish(self) -> np.ndarray:
        """Close the open slot; return its pole (if any) as a (0,) or (1,) POLE_DTYPE array."""
        out = [self._close()] if self.state.pending else []
        return _stack(out)

    def _close(self) -> np.ndarray:
        st = self.state
        cfg = self.config
        sp = st.pending[0] if len(st.pending) == 1 else np.concatenate(st.pending)
        st.pending = []
        if cfg.method == "paper":
            pole = paper_pole(sp["theta"], sp["rho"], sp["polarity"],
                              max_dtheta_deg=cfg.max_dtheta_deg,
                              min_width_px=cfg.min_width_px, row=cfg.row)
        else:
            pole, st.track = self._robust(sp)
        rec = np.empty(0 if pole is None else 1, POLE_DTYPE)
        if pole is not None:
            rec["t"] = (st.slot + 1) * cfg.slot_us
            rec["theta"], rec["width"], rec["offset"] = pole[:3]
            rec["edges"] = pole[3] if len(pole) > 3 else 2
        return rec

    def _robust(self, sp: np.ndarray):
        """The robust method on the open slot's spikes ``sp``: (pole or None, track)."""
        st, cfg = self.state, self.config
        weight = sp["votes"].astype(np.float64) if "votes" in sp.dtype.names else None
        start = st.slot * cfg.slot_us
        ev = self._slot_event_rows()
        events = None if ev is None else (ev["x"], ev["y"], ev["t"], ev["p"])
        if self.reference:
            return robust_pole(sp["theta"].astype(np.int64), sp["rho"].astype(np.int64),
                               sp["t"] - start, sp["polarity"], cfg, st.track, st.slot, weight,
                               None if events is None else event_columns(events, start))
        return robust_pole_fast(sp["theta"], sp["rho"], sp["t"], sp["polarity"], cfg,
                                st.track, st.slot, weight, events, t0=start, events_t0=start)

    def _slot_event_rows(self):
        """The open slot's events (rows of the stored ones), or None."""
        st = self.state
        if not st.events:
            return None
        ev = _joined(st.events)[0]
        start = st.slot * self.config.slot_us
        end = start + self.config.slot_us
        a, b = np.searchsorted(ev["t"], [start, end])  # events come in time order
        st.events = [ev[b:]]
        ev = ev[a:b]
        return ev if ev.size else None


def _joined(parts: list) -> list:
    """The non-empty ``parts`` as one array (a list of one; the last part if all are
    empty), concatenated only where there are several."""
    full = [p for p in parts if p.size]
    if len(full) > 1:
        return [np.concatenate(full)]
    return full or parts[-1:]


def _stack(parts: list) -> np.ndarray:
    if not parts:
        return np.empty(0, POLE_DTYPE)
    return np.concatenate(parts)


def detect_poles(spikes: np.ndarray, config: PoleConfig | None = None,
                 events: np.ndarray | None = None) -> np.ndarray:
    """Run a fresh :class:`PoleDetector` over a whole spike array (process + finish);
    ``events``: the events they came from (see :meth:`PoleDetector.process`)."""
    det = PoleDetector(config)
    return np.concatenate([det.process(spikes, events=events), det.finish()])
