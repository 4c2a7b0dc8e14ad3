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

from dataclasses import dataclass, field

import numpy as np

from eventkit.camera import Camera
from eventkit.errors import EventkitError
from eventkit.events import check_monotonic
from eventkit.perception.lines import LINE_ROW_DTYPE, line_column, line_rows
from eventkit.perception.pole.config import PoleConfig
from eventkit.perception.pole.robust import Track, event_columns
from eventkit.perception.pole.target import robust_pole, robust_pole_reference, slot_lines
from eventkit.perception.slots import advance, check_not_before, slot_runs

POLE_DTYPE = np.dtype([("t", "<i8"), ("theta", "<f4"), ("width", "<f4"), ("offset", "<f4"),
                       ("edges", "u1")])
"""dtype of a pole detection: ``t`` µs (int64, end of the time slot, exclusive), ``theta``
deg (float32, Hough angle of the centre line, 90 = vertical), ``width`` px (float32, distance
between the two edges, perpendicular to them), ``offset`` px (float32, ``l``: the centre
line's column at the reference row, from the left edge), ``edges`` (uint8: 2 when both edges
were measured in the slot; 1 when only one was in view and ``width`` is the track's, the
robust method's one-edge mode; 0 when neither was seen and the robust method's track
predicted the pole, see :attr:`PoleConfig.coast_slots`)."""

_SPIKE_FIELDS = ("t", "theta", "rho", "polarity")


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
    lines: list = field(default_factory=list)
    """With ``keep_lines``: the closed slots' lines (:data:`LINE_ROW_DTYPE` arrays) not yet
    taken by :meth:`PoleDetector.take_lines`."""


class PoleDetector:
    """Streaming pole detector: one pole per time slot at most (Algorithm 2).

    Parameters
    ----------
    config : PoleConfig, optional
    camera : Camera, optional
        The sensor (size, field of view); by default the config's (the DVS128).
    keep_lines : bool, optional
        Also keep each closed slot's lines (:meth:`take_lines`, the ``/lines`` group).
    reference : bool, optional
        Run the robust method's plain NumPy/Python reference (:func:`robust_pole_reference`) rather
        than its kernels (:func:`eventkit.perception.pole.target.robust_pole`); the poles are
        the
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

    def __init__(self, config: PoleConfig | None = None, *, camera: Camera | None = None,
                 reference: bool = False, keep_lines: bool = False):
        self.config = (config if config is not None else PoleConfig()).on(camera)
        self.reference = reference
        self.keep_lines = keep_lines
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
        lines = [] if self.keep_lines else None
        if cfg.method == "paper":
            pole = paper_pole(sp["theta"], sp["rho"], sp["polarity"],
                              max_dtheta_deg=cfg.max_dtheta_deg,
                              min_width_px=cfg.min_width_px, row=cfg.row_px)
            if lines is not None:
                lines.append(self._paper_lines(sp))
        else:
            pole, st.track = self._robust(sp, lines)
        if lines:
            st.lines.append(line_rows(*lines[0], (st.slot + 1) * cfg.slot_us, cfg.row_px,
                                      pole))
        rec = np.empty(0 if pole is None else 1, POLE_DTYPE)
        if pole is not None:
            rec["t"] = (st.slot + 1) * cfg.slot_us
            rec["theta"], rec["width"], rec["offset"] = pole[:3]
            rec["edges"] = pole[3] if len(pole) > 3 else 2
        return rec

    def take_lines(self) -> np.ndarray:
        """The lines of the slots closed since the last call (``keep_lines``), in time
        order: :data:`~eventkit.perception.lines.LINE_ROW_DTYPE` rows."""
        out = (np.concatenate(self.state.lines) if self.state.lines
               else np.empty(0, LINE_ROW_DTYPE))
        self.state.lines = []
        return out

    def _paper_lines(self, sp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The lines the robust method would cluster from ``sp`` (the paper's rule pairs
        spikes, not lines; ``/lines`` shows the same clusters for both methods)."""
        t = sp["t"] - self.state.slot * self.config.slot_us
        on = sp["polarity"] > 0
        return tuple(slot_lines(sp["theta"][m].astype(np.int64), sp["rho"][m].astype(np.int64),
                                t[m], np.ones(int(m.sum())), self.config) for m in (on, ~on))

    def _robust(self, sp: np.ndarray, lines: list | None = None):
        """The robust method on the open slot's spikes ``sp``: (pole or None, track)."""
        st, cfg = self.state, self.config
        weight = sp["votes"].astype(np.float64) if "votes" in sp.dtype.names else None
        start = st.slot * cfg.slot_us
        ev = self._slot_event_rows()
        events = None if ev is None else (ev["x"], ev["y"], ev["t"], ev["p"])
        if self.reference:
            return robust_pole_reference(
                sp["theta"].astype(np.int64), sp["rho"].astype(np.int64), sp["t"] - start,
                sp["polarity"], cfg, st.track, st.slot, weight,
                None if events is None else event_columns(events, start), lines_out=lines)
        return robust_pole(sp["theta"], sp["rho"], sp["t"], sp["polarity"], cfg, st.track,
                           st.slot, weight, events, t0=start, events_t0=start, lines_out=lines)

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
