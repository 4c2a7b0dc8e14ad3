"""The pole detector's configuration (:class:`PoleConfig`), in a module of its own so that the
detector (:mod:`eventkit.perception.pole.detector`) and the robust method's modules it uses
(:mod:`eventkit.perception.pole.robust`, :mod:`eventkit.perception.pole.target`,
:mod:`eventkit.perception.pole.refine`) all import it from here, and none of them from
another. The sensor's size is the camera's (:class:`~eventkit.camera.CameraBound`), not a
parameter."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from eventkit.camera import CameraBound
from eventkit.config import check_bools, check_ints, check_numbers
from eventkit.errors import ConfigError

METHODS = ("paper", "robust")
"""The pole rules: the paper's Algorithm 2 as worded, and ours."""


@dataclass(frozen=True, kw_only=True)
class PoleConfig(CameraBound):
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
    row: float | None = None
    """Image row at which the column ``l`` is measured, px; None: the sensor's middle row,
    ``height / 2`` (64 on the DVS128, as the paper's Algorithm 3: ``l − 64``)."""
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
    (:func:`eventkit.perception.lines.merge_moving`; ours: at 250 px/s an edge crosses 12 px in a
    slot,
    twice the window)."""
    refine_events: bool = True
    """Robust: refit the chosen pair's edges to the slot's events when the detector is given
    them (:func:`eventkit.perception.pole.refine.refine_pair`; ours)."""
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
    # --- target identity (eventkit.perception.pole.target)
    # ------------------------------------------
    acquire_min_share: float = 0.5
    """Robust, first lock: a pair is pole-like with at least this share of the strongest
    pair's support (ours; docs/algorithms.md, "Target identity")."""
    acquire_extent_share: float = 1.0
    """Robust, first lock: of the pole-like pairs, those whose weaker edge covers at least
    this share of the tallest one's image rows compete, nearest the centre first (ours: a
    pole spans the view; a box or a short cylinder behind it does not)."""
    acquire_extent_edge: str = "weaker"
    """Robust, first lock: whose rows measure a pair's extent, ``weaker`` (the edge with
    fewer) or ``stronger`` (a bright pole's shaded side may make only a short edge; its lit
    side spans the pole's height)."""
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
            "slot_ms", "max_dtheta_deg", "min_width_px", "max_tilt_deg",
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
        if self.acquire_extent_edge not in ("weaker", "stronger"):
            raise ConfigError(f"pole.acquire_extent_edge={self.acquire_extent_edge!r}: "
                              "expected 'weaker' or 'stronger'")
        if self.method not in METHODS:
            raise ConfigError(f"pole.method={self.method!r}: expected one of {METHODS}")
        if self.row is not None and not (isinstance(self.row, int | float | np.number)
                                         and math.isfinite(self.row)):
            raise ConfigError(f"pole.row={self.row!r}: must be a finite row, px, or null")
        check_ints("pole", self, ["min_support", "max_lines",
                                  "track_timeout_slots", "refine_min_events", "confirm_hits"],
                   minimum=1)
        check_ints("pole", self, ["cluster_dtheta_deg", "cluster_drho_px", "coast_slots"])
        if self.max_width_px is not None and (
                isinstance(self.max_width_px, bool)
                or not isinstance(self.max_width_px, int | float | np.number)):
            raise ConfigError(f"pole.max_width_px={self.max_width_px!r}: must be a number")
        if self.max_width_px is not None and not self.max_width_px > self.min_width_px:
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
    def row_px(self) -> float:
        """:attr:`row`, or the camera's middle row where it is None."""
        return float(self.camera.height / 2 if self.row is None else self.row)

    @property
    def width_limit_px(self) -> float:
        """The largest width the robust method accepts, px (see :attr:`max_width_px`)."""
        return float(self.sensor_width - 2 if self.max_width_px is None else self.max_width_px)

    @property
    def memory_slots(self) -> int:
        """:attr:`memory_s` in slots (at least ``track_timeout_slots``)."""
        return max(self.track_timeout_slots, int(round(self.memory_s * 1000 / self.slot_ms)))

    @functools.cached_property
    def slot_us(self) -> int:
        """The time slot in integer µs."""
        return int(round(self.slot_ms * 1000))
