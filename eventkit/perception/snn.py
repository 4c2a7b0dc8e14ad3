"""The spiking Hough network of the paper's Algorithm 1: LIF neurons detecting lines.

Every event ``(t, x, y, p)`` excites, for each angle ``theta = 0..179`` deg, the neuron
``(theta, rho)`` with ``rho = floor(x sin(theta) + y cos(theta) + 0.5)``, ``rho = 1..n_rho``
(a ``rho`` outside that range excites nothing). ``n_rho`` is the sensor's diagonal between
pixel centres, rounded up (:func:`rho_count`): 180 on the paper's DVS128, so 180 x 180
neurons there, 180 x 299 on a 240 x 180 DAVIS240. A neuron's potential leaks linearly toward 0
at ``decay_per_ms``, an ON event adds +1 and an OFF event -1, and when ``|v|`` reaches
``threshold`` the neuron emits a spike ``(t, theta, rho, sign v)`` and it and its 7x7
neighbourhood are reset to 0 (local inhibition).

The arithmetic is fixed exactly (see ``docs/snn.md`` and ``docs/design.md``), because the network is
chaotic: potentials are integers, in units of ``1/scale`` of the paper's unit, where ``scale``
is the smallest integer that makes the input, the leak per microsecond and the threshold
integers (10,000 for the paper's values: input 10,000, leak 3 per µs, threshold 400,000).

Two implementations compute the same spikes: :class:`HoughSNN` (the numba kernel of
:mod:`eventkit.perception._snn_kernel` behind the stage protocol) and :func:`hough_reference` (plain
Python, the oracle for the tests).

Examples
--------
>>> from eventkit.synthetic import straight_edge
>>> events = straight_edge(90, 60, n_events=400, duration_us=1000, rng=0)
>>> spikes = HoughSNN().process(events)
>>> spikes[0]["theta"], spikes[0]["rho"], spikes[0]["polarity"]
(np.int16(90), np.int16(60), np.int8(1))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from eventkit.errors import ConfigError, EventkitError, OutOfBoundsError
from eventkit.events import EVENT_DTYPE, SPIKE_DTYPE, check_bounds, check_monotonic
from eventkit.perception._snn_kernel import (  # noqa: F401  (the kernel's names, used and tested here)
    _BLOCK,
    _COS,
    _COS_K,
    _DUMMY,
    _MAX_UNITS,
    _REBASE,
    _SIN,
    _SIN_K,
    N_RHO,
    N_THETA,
    _hough_kernel,
    _index_table,
    _theta_ranges,
    dummy_index,
    rho_count,
)

__all__ = ["N_THETA", "N_RHO", "SNNConfig", "SNNState", "HoughSNN", "hough_reference",
           "rho_count"]



def _exact(value: float) -> Fraction:
    """The decimal number a user wrote (``0.3``, not the binary double nearest to it)."""
    return Fraction(repr(float(value)))


def _check_number(name: str, value, *, minimum: float, strict: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"snn.{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < minimum or (strict and v == minimum):
        op = ">" if strict else ">="
        raise ConfigError(f"snn.{name}: must be finite and {op} {minimum}, got {value!r}")


def _check_int(name: str, value, *, minimum: int, maximum: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"snn.{name}: expected an integer, got {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        upper = "" if maximum is None else f" and <= {maximum}"
        raise ConfigError(f"snn.{name}: must be >= {minimum}{upper}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class SNNConfig:
    """Parameters of the Hough network.

    Examples
    --------
    >>> SNNConfig().integer_units()
    (10000, 3, 400000)
    >>> SNNConfig(decay_per_ms=0.25).integer_units()
    (4000, 1, 160000)
    >>> SNNConfig(threshold=30.5, decay_per_ms=0.05).integer_units()
    (20000, 1, 610000)
    """

    threshold: float = 40.0
    """Firing threshold v_th on ``|v|``, in inputs (paper, Algorithm 1: v_th = 40)."""

    decay_per_ms: float = 0.3
    """Leak lambda of ``|v|``, inputs per millisecond (paper, Algorithm 1: 0.3/ms)."""

    inhibition: int = 3
    """Half-size of the reset neighbourhood: ``theta +- 3``, ``rho +- 3`` is the paper's 7x7
    local inhibition (Sect. 4.1); 0 resets only the neuron that fired."""

    refractory_us: int = 0
    """Refractory period, µs: a neuron that fired ignores its input for this long (the
    paper's background section describes one but gives no value; ours: default 0)."""

    def __post_init__(self) -> None:
        _check_number("threshold", self.threshold, minimum=0.0, strict=True)
        _check_number("decay_per_ms", self.decay_per_ms, minimum=0.0, strict=False)
        _check_int("inhibition", self.inhibition, minimum=0, maximum=N_THETA - 1)
        _check_int("refractory_us", self.refractory_us, minimum=0)
        self.integer_units()  # raises ConfigError if not exactly representable

    def integer_units(self) -> tuple[int, int, int]:
        """The exact integer arithmetic: ``(input, leak per µs, threshold)``.

        All three are integers in units of ``1/input`` of the paper's unit; ``input`` is the
        smallest integer that makes the leak per microsecond (``decay_per_ms / 1000``) and the
        threshold integers. The values are read as the decimals written (``0.3`` is 3/10).

        Raises
        ------
        ConfigError
            If the values need so fine a unit that the integers would not fit (e.g.
            ``decay_per_ms=1/3``, which has no finite decimal).
        """
        lam = _exact(self.decay_per_ms) / 1000
        thr = _exact(self.threshold)
        scale = math.lcm(lam.denominator, thr.denominator)
        thr_units = thr * scale
        if thr_units + scale > _MAX_UNITS:
            raise ConfigError(
                f"snn.threshold={self.threshold!r}, snn.decay_per_ms={self.decay_per_ms!r}: "
                f"not representable exactly as integers (a unit of 1/{scale} is needed); "
                "use values with fewer decimals"
            )
        return int(scale), int(lam * scale), int(thr_units)


@dataclass
class SNNState:
    """Everything :class:`HoughSNN` remembers between chunks (plain NumPy, picklable).

    Attributes
    ----------
    w : (180 * n_rho + 1,) int32 ndarray
        Encoded potentials of neuron ``(theta, rho)`` at index ``theta * n_rho + rho - 1``
        (the last cell is a dummy that stays 0): ``w = 0`` for ``v = 0``, otherwise
        ``w = sign(v) * (|v| + leak * (t_last - t_base))`` in integer units. The decayed
        magnitude at a time ``t`` is then ``max(|w| - leak * (t - t_base), 0)``, which is
        exactly ``max(|v| - leak * (t - t_last), 0)``: one array holds both ``v`` and
        ``t_last``.
    refractory_until : (180 * n_rho + 1,) or (0,) int64 ndarray
        Time (µs) before which each neuron ignores its input; empty when
        ``refractory_us == 0``.
    t_base : int or None
        Time origin of the encoding, µs: the first event's time, moved forward (exactly) when
        the leak term would leave the int32 range. None before any event.
    t_prev : int or None
        Timestamp of the last event processed, µs.
    n_events : int
        Number of events processed so far.
    """

    w: np.ndarray
    refractory_until: np.ndarray
    t_base: int | None = None
    t_prev: int | None = None
    n_events: int = 0




def _empty_spikes() -> np.ndarray:
    return np.empty(0, dtype=SPIKE_DTYPE)


def _as_events(events, width: int, height: int, offset: int) -> np.ndarray:
    """Check an event chunk; return it, or a converted copy if its dtype is not EVENT_DTYPE."""
    if not isinstance(events, np.ndarray) or events.ndim != 1:
        raise EventkitError(
            f"HoughSNN.process: expected a 1-D structured event array (EVENT_DTYPE), got "
            f"{type(events).__name__} {getattr(events, 'shape', '')}".rstrip()
        )
    if events.dtype == EVENT_DTYPE:
        check_bounds(events, width, height, offset=offset, where="HoughSNN input")
        return events
    names = events.dtype.names
    if names is None:
        raise EventkitError(
            f"HoughSNN.process: expected a structured event array with the fields t, x, y, p, "
            f"got dtype {events.dtype}; build it with eventkit.events.make_events"
        )
    missing = [f for f in ("t", "x", "y", "p") if f not in names]
    if missing:
        raise EventkitError(
            f"HoughSNN.process: event array lacks the field(s) {', '.join(missing)} "
            f"(dtype {events.dtype}); build it with eventkit.events.make_events"
        )
    for f in ("t", "x", "y", "p"):
        if events.dtype[f].kind not in "iub":
            raise EventkitError(
                f"HoughSNN.process: field {f!r} must be integer, got {events.dtype[f]}"
            )
    for f, size in (("x", width), ("y", height)):
        col = events[f]
        if col.size and (col.min() < 0 or col.max() >= size):
            i = int(np.flatnonzero((col < 0) | (col >= size))[0])
            raise OutOfBoundsError(
                f"HoughSNN input: event index {offset + i} at (x={int(events['x'][i])}, "
                f"y={int(events['y'][i])}) lies outside the {width}x{height} sensor; "
                "pass the right width/height"
            )
    out = np.empty(events.shape[0], dtype=EVENT_DTYPE)
    out["t"] = events["t"]
    out["x"] = events["x"]
    out["y"] = events["y"]
    out["p"] = events["p"] != 0
    return out


class HoughSNN:
    """The Hough network as a stage: events in, line spikes out.

    Parameters
    ----------
    config : SNNConfig, optional
        Threshold, leak, inhibition and refractory period; the paper's by default.
    width, height : int
        Sensor size, px; events outside it are rejected. The grid's distances run to
        :func:`rho_count` (the diagonal), so every pixel excites the angles where its
        ``rho`` is positive.

    Notes
    -----
    ``process`` is chunking-invariant: any cut of a stream into chunks gives byte-identical
    spikes. It never modifies its input, returns fresh arrays, and the whole state is the
    picklable :class:`SNNState` in ``self.state``. Spikes come in event order, and within one
    event in order of ``theta``. Besides the state, the kernel reads two constant tables: the
    sin/cos of each angle and, per pixel, the range of angles whose rho lies in 1..n_rho
    (2 bytes per pixel) and the neuron index of each angle (2 bytes per pixel and angle,
    where that stays below 64 MiB), see :attr:`table_nbytes`.

    Examples
    --------
    >>> from eventkit.events import make_events
    >>> snn = HoughSNN()
    >>> ev = make_events([0] * 40, [40] * 40, [0] * 40, [1] * 40)
    >>> spikes = snn.process(ev)       # 40 ON inputs at one pixel fire theta = 1, 5, ..., 177
    >>> len(spikes), spikes["theta"][:3].tolist(), spikes["rho"][:3].tolist()
    (45, [1, 5, 9], [1, 3, 6])
    >>> len(snn.finish())
    0
    """

    def __init__(self, config: SNNConfig | None = None, *, width: int = 128,
                 height: int = 128) -> None:
        self.config = SNNConfig() if config is None else config
        if not isinstance(self.config, SNNConfig):
            raise ConfigError(f"HoughSNN: config must be an SNNConfig, got {config!r}")
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(f"HoughSNN: {name} must be a positive integer, got {v!r}")
        if width > 65536 or height > 65536:
            raise ConfigError(f"HoughSNN: sensor {width}x{height} exceeds 65536 px (uint16)")
        self.width = int(width)
        self.height = int(height)
        self.n_rho = rho_count(self.width, self.height)
        """Distances of the grid: ``rho = 1..n_rho`` px (180 on the DVS128)."""
        self._units = self.config.integer_units()
        self.reset()

    def reset(self) -> None:
        """Return to the state of a freshly built network (all potentials 0)."""
        dummy = dummy_index(self.n_rho)
        n_refr = dummy + 1 if self.config.refractory_us > 0 else 0
        self.state = SNNState(
            w=np.zeros(dummy + 1, dtype=np.int32),
            refractory_until=np.full(n_refr, np.iinfo(np.int64).min, dtype=np.int64),
        )

    @property
    def state_nbytes(self) -> int:
        """Bytes of state: the encoded potentials and, if used, the refractory times."""
        return int(self.state.w.nbytes + self.state.refractory_until.nbytes)

    @property
    def table_nbytes(self) -> int:
        """Bytes of the constant tables the kernel reads: sin/cos, per-pixel angle ranges and
        (on sensors up to about 170,000 px) the per-pixel neuron indices."""
        lo, hi = _theta_ranges(self.width, self.height)
        table = _index_table(self.width, self.height)
        return int(_SIN_K.nbytes + _COS_K.nbytes + lo.nbytes + hi.nbytes + table.nbytes)

    def process(self, events: np.ndarray) -> np.ndarray:
        """Feed one chunk of events; return the spikes it caused.

        Parameters
        ----------
        events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
            Time-ordered (non-decreasing ``t``, also across chunks). Other integer dtypes with
            the fields ``t, x, y, p`` are converted (any nonzero ``p`` is ON).

        Returns
        -------
        spikes : (M,) structured ndarray of :data:`~eventkit.events.SPIKE_DTYPE`
            ``t`` µs, ``theta`` deg 0-179, ``rho`` px 1-n_rho, ``polarity`` +1/-1.

        Raises
        ------
        EventkitError
            If ``events`` is not an event array.
        NonMonotonicTimestampsError
            If a timestamp is smaller than the one before it (in this or an earlier chunk).
        OutOfBoundsError
            If an event lies outside the ``width`` x ``height`` sensor.
        """
        st = self.state
        ev = _as_events(events, self.width, self.height, st.n_events)
        n = ev.shape[0]
        if n == 0:
            return _empty_spikes()
        t = ev["t"]
        check_monotonic(t, previous=st.t_prev, offset=st.n_events, where="HoughSNN input")
        t_base = int(t[0]) if st.t_base is None else st.t_base
        scale, leak, thr = self._units
        lo, hi = _theta_ranges(self.width, self.height)
        table = _index_table(self.width, self.height)
        max_dt = (_REBASE - 1) // leak if leak > 0 else np.iinfo(np.int64).max
        use_refr = self.config.refractory_us > 0
        cap = max(N_THETA, min(n * N_THETA, 1 << 16))
        out_t = np.empty(cap, np.int64)
        out_theta = np.empty(cap, np.int16)
        out_rho = np.empty(cap, np.int16)
        out_pol = np.empty(cap, np.int8)
        pieces = []
        start = 0
        while start < n:
            start, k, t_base = _hough_kernel(
                t, ev["x"], ev["y"], ev["p"], start, st.w, st.refractory_until, use_refr,
                lo, hi, table, self.width, _SIN_K, _COS_K, t_base, max_dt, scale, leak, thr,
                self.config.inhibition, self.config.refractory_us,
                out_t, out_theta, out_rho, out_pol, self.n_rho,
            )
            piece = np.empty(k, dtype=SPIKE_DTYPE)
            piece["t"], piece["theta"] = out_t[:k], out_theta[:k]
            piece["rho"], piece["polarity"] = out_rho[:k], out_pol[:k]
            pieces.append(piece)
        st.t_base = int(t_base)
        st.t_prev = int(t[-1])
        st.n_events += n
        return pieces[0] if len(pieces) == 1 else np.concatenate(pieces)

    def finish(self) -> np.ndarray:
        """End of the stream: the network holds no pending output, so no spikes."""
        return _empty_spikes()

    def potentials(self, t: int | None = None) -> np.ndarray:
        """The membrane potentials, in the paper's units, for visualisation.

        Parameters
        ----------
        t : int, optional
            Time (µs) to decay the potentials to; not before the last event processed.
            By default the time of the last event processed.

        Returns
        -------
        v : (180, n_rho) float64 ndarray
            A copy; rows ``theta`` 0-179, columns ``rho - 1``; an input counts +-1 and the
            threshold is ``config.threshold``.
        """
        st = self.state
        if st.t_base is None:
            return np.zeros((N_THETA, self.n_rho), dtype=np.float64)
        when = st.t_prev if t is None else int(t)
        if when < st.t_prev:
            raise EventkitError(
                f"HoughSNN.potentials: t={when} us is before the last event processed "
                f"({st.t_prev} us); potentials are only known from then on"
            )
        scale, leak, _ = self._units
        w = st.w[:dummy_index(self.n_rho)].astype(np.int64).reshape(N_THETA, self.n_rho)
        mag = np.maximum(np.abs(w) - min(leak * (when - st.t_base), 2**31), 0)
        return (np.sign(w) * mag).astype(np.float64) / scale


def hough_reference(events: np.ndarray, config: SNNConfig | None = None, *,
                    return_potentials: bool = False, width: int = 128, height: int = 128):
    """The Hough network in plain Python: slow, simple, the oracle for :class:`HoughSNN`.

    Follows Algorithm 1 and docs/snn.md literally, one event and one angle at a time, with
    Python integers (no overflow) for the potentials and a separate ``t_last`` per neuron.

    Parameters
    ----------
    events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
        Time-ordered events (not checked).
    config : SNNConfig, optional
        The paper's parameters by default.
    return_potentials : bool
        Also return the potentials at the time of the last event.
    width, height : int
        Sensor size, px: the grid's distances run to ``rho_count(width, height)``.

    Returns
    -------
    spikes : (M,) structured ndarray of :data:`~eventkit.events.SPIKE_DTYPE`
    potentials : (180, n_rho) float64 ndarray
        Only with ``return_potentials``: rows ``theta``, columns ``rho - 1``, paper units,
        as :meth:`HoughSNN.potentials` gives them.

    Examples
    --------
    >>> from eventkit.events import make_events
    >>> ev = make_events([0] * 40, [40] * 40, [0] * 40, [0] * 40)
    >>> sp = hough_reference(ev)
    >>> len(sp), int(sp["theta"][0]), int(sp["polarity"][0])
    (45, 1, -1)
    """
    cfg = SNNConfig() if config is None else config
    # Integer units: 1/unit of an input, with the leak per µs and the threshold integers.
    leak_per_us = Fraction(repr(float(cfg.decay_per_ms))) / 1000
    threshold = Fraction(repr(float(cfg.threshold)))
    unit = math.lcm(leak_per_us.denominator, threshold.denominator)
    one = unit
    leak = int(leak_per_us * unit)
    v_th = int(threshold * unit)
    sins = [float(np.sin(np.deg2rad(float(th)))) for th in range(180)]
    coss = [float(np.cos(np.deg2rad(float(th)))) for th in range(180)]
    n_rho = rho_count(width, height)
    v = [[0] * n_rho for _ in range(180)]
    t_last = [[0] * n_rho for _ in range(180)]
    blocked_until = [[None] * n_rho for _ in range(180)]
    h = cfg.inhibition
    spikes = []
    for t, x, y, p in zip(events["t"].tolist(), events["x"].tolist(), events["y"].tolist(),
                          events["p"].tolist(), strict=True):
        s = one if p else -one
        for th in range(180):
            rho = math.floor(x * sins[th] + y * coss[th] + 0.5)
            if rho < 1 or rho > n_rho:
                continue
            col = rho - 1
            if blocked_until[th][col] is not None and t < blocked_until[th][col]:
                continue  # refractory: the input is ignored
            # Algorithm 1: v <- sign(v) max(|v| - lambda (t - t_last), 0); v <- v + s
            old = v[th][col]
            sign = (old > 0) - (old < 0)
            new = sign * max(abs(old) - leak * (t - t_last[th][col]), 0) + s
            t_last[th][col] = t
            if abs(new) >= v_th:
                spikes.append((t, th, rho, 1 if new > 0 else -1))
                for a in range(max(th - h, 0), min(th + h, 179) + 1):
                    for b in range(max(col - h, 0), min(col + h, n_rho - 1) + 1):
                        v[a][b] = 0
                if cfg.refractory_us > 0:
                    blocked_until[th][col] = t + cfg.refractory_us
            else:
                v[th][col] = new
    out = np.empty(len(spikes), dtype=SPIKE_DTYPE)
    if spikes:
        cols = list(zip(*spikes, strict=True))
        out["t"], out["theta"], out["rho"], out["polarity"] = cols
    if not return_potentials:
        return out
    pot = np.zeros((180, n_rho), dtype=np.float64)
    if len(events):
        t_end = int(events["t"][-1])
        for th in range(180):
            for col in range(n_rho):
                old = v[th][col]
                sign = (old > 0) - (old < 0)
                pot[th, col] = sign * max(abs(old) - leak * (t_end - t_last[th][col]), 0) / unit
    return out, pot
