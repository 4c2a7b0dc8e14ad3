"""Other people's detectors: the plugin contract of docs/benchmark.md, as a stage.

A detector is named ``MODULE:NAME`` (any importable module, e.g. a file on ``PYTHONPATH``)
or by the name of an entry point in the group ``eventkit.detectors`` of an installed
package. ``NAME(width=W, height=H, **params)`` builds it; its ``detect(events, t_end_us)`` is
called once per slot (50 ms by default), in time order, with that slot's events (an
:data:`~eventkit.events.EVENT_DTYPE` array, ``t_end_us − slot ≤ t < t_end_us``; empty for a
slot without events), and returns None or a mapping with ``offset`` (px, the pole's centre
column), ``width`` (px) and optionally ``theta`` (deg, 90 = vertical). Each answer becomes
a row of :data:`~eventkit.perception.pole.detector.POLE_DTYPE` with ``t = t_end_us``, and
goes through depth and control like the built-in detector's poles. An optional
``finish()`` is called once at the end of the stream.

:class:`PluginPoles` is that stage; :func:`load_detector` finds the class and says what
it is (:func:`provenance`: module, class, package version, params).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE, check_monotonic
from eventkit.perception.pole.detector import POLE_DTYPE
from eventkit.perception.slots import advance, check_not_before
from eventkit.perception.stage import (
    BUILT_IN,
    DETECTORS,
    ENTRY_POINT_GROUP,
    installed_detectors,
)


class PluginError(EventkitError):
    """A detector plugin cannot be loaded, refuses its parameters, raises or answers
    something that is not a pole."""


def is_plugin(name: str) -> bool:
    """Whether ``--detector name`` names a plugin (not ``snn`` or ``opencv``)."""
    return name not in DETECTORS


def load_detector(spec: str) -> Callable[..., Any]:
    """The detector class (or factory) that ``spec`` names.

    Raises
    ------
    PluginError
        ``spec`` is neither ``MODULE:NAME`` nor an installed entry point, or importing it
        fails (the cause is named).
    """
    target = spec if ":" in spec else installed_detectors().get(spec)
    if target is None:
        known = ", ".join(["snn", "opencv", *sorted(installed_detectors())])
        raise PluginError(f"--detector {spec}: not a detector; give MODULE:NAME or one of "
                          f"{known}")
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as e:  # its own ImportError, SyntaxError, anything its import raises
        raise PluginError(f"--detector {spec}: cannot import {module_name} "
                          f"({type(e).__name__}: {e}); is it on PYTHONPATH?") from e
    obj: Any = module
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise PluginError(f"--detector {spec}: {module_name} has no {attr}")
    if not callable(obj):
        raise PluginError(f"--detector {spec}: {attr} is not a class or function")
    return obj


def provenance(spec: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """What a detector is, for the files and metrics it produced: ``spec``, ``module``,
    ``name``, ``version`` (of the package that holds the module, or ``""``), ``params``.

    Examples
    --------
    >>> p = provenance("snn", {})
    >>> p["module"], p["name"], p["version"] != ""
    ('eventkit.perception.snn', 'HoughSNN', True)
    """
    if spec in BUILT_IN:
        from eventkit._version import __version__

        module, name = BUILT_IN[spec]
        return {"spec": spec, "module": module, "name": name, "version": __version__,
                "params": dict(params)}
    factory = load_detector(spec)
    module = getattr(factory, "__module__", "") or ""
    return {"spec": spec, "module": module,
            "name": getattr(factory, "__qualname__", getattr(factory, "__name__", "")),
            "version": _version(spec, module), "params": dict(params)}


def _version(spec: str, module: str) -> str:
    """The version of what ``spec`` names: the distribution that offers the entry point,
    else the one that holds the spec's module, else that module's ``__version__``."""
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == spec and ep.dist is not None:
            return str(ep.dist.version)
    named = spec.partition(":")[0] if ":" in spec else module
    try:
        dists = importlib.metadata.packages_distributions().get(named.split(".")[0], [])
        if dists:
            return importlib.metadata.version(dists[0])
    except importlib.metadata.PackageNotFoundError:
        pass
    return str(getattr(importlib.import_module(named), "__version__", "")) if named else ""


def _answer_row(answer: Any, spec: str, t_end: int) -> tuple | None:
    """``(theta, width, offset)`` of one answer, or None; anything else is refused."""
    if answer is None:
        return None
    where = f"detector {spec}: slot ending at {t_end} us"
    if not isinstance(answer, Mapping):
        raise PluginError(f"{where}: detect() returned {type(answer).__name__}; return None "
                          "or a mapping with 'offset' and 'width' (px)")
    values = []
    for key, default in (("theta", 90.0), ("width", None), ("offset", None)):
        value = answer.get(key, default)
        if value is None:
            raise PluginError(f"{where}: the answer has no {key!r}; give 'offset' and "
                              "'width' in px")
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if not math.isfinite(number) or isinstance(value, bool):
            raise PluginError(f"{where}: {key}={value!r} is not a finite number")
        values.append(number)
    if values[1] <= 0:
        raise PluginError(f"{where}: width={values[1]!r} must be > 0 px")
    return tuple(values)


class PluginPoles:
    """The stage that asks a plugin detector for each slot's pole.

    Parameters
    ----------
    spec : str
        ``MODULE:NAME`` or an installed entry point's name.
    width, height : int
        Sensor size, px, given to the detector.
    params : mapping, optional
        Keyword arguments for the detector (``--set detector.KEY=VALUE``).
    slot_us : int
        Slot length, µs (the pole stage's ``slot_ms``).

    Notes
    -----
    Slot ``k`` holds the events with ``k·slot ≤ t < (k+1)·slot``; every slot from 0 to the
    last one closed is asked, those without events with an empty array. A slot is closed when
    ``process(events, until=u)`` says no earlier event is to come (slots ending at or before
    ``u``), when a later event arrives, or at :meth:`finish`.
    """

    def __init__(self, spec: str, *, width: int, height: int,
                 params: Mapping[str, Any] | None = None, slot_us: int = 50_000):
        self.spec, self.width, self.height = spec, int(width), int(height)
        self.params = dict(params or {})
        self.slot_us = int(slot_us)
        self._factory = load_detector(spec)
        self.reset()

    def reset(self) -> None:
        """A new detector and no pending events."""
        try:
            self.detector = self._factory(width=self.width, height=self.height, **self.params)
        except Exception as e:
            raise PluginError(f"detector {self.spec}: building it with width={self.width}, "
                              f"height={self.height}, params {self.params} raised "
                              f"{type(e).__name__}: {e}") from e
        if not callable(getattr(self.detector, "detect", None)):
            raise PluginError(f"detector {self.spec}: the object it builds has no "
                              "detect(events, t_end_us) method")
        self._next_slot = 0
        self._pending: list[np.ndarray] = []
        self._last_t: int | None = None
        self._complete_until: int | None = None

    def process(self, events: np.ndarray, until: int | None = None) -> np.ndarray:
        """Take a chunk of time-ordered events; return the poles of the slots it closes."""
        ev = np.asarray(events)
        t = ev["t"] if ev.size else np.empty(0, np.int64)
        check_monotonic(t, previous=self._last_t, where=f"detector {self.spec}: events")
        check_not_before(t, self._complete_until, f"detector {self.spec}: event")
        if t.size:
            self._last_t = int(t[-1])
            self._pending.append(ev[["t", "x", "y", "p"]].astype(EVENT_DTYPE))
        closed_before = self._last_t // self.slot_us if t.size else self._next_slot
        if until is not None:
            self._complete_until = advance(self._complete_until, until)
            closed_before = max(closed_before, int(until) // self.slot_us)
        return self._close_until(closed_before)

    def finish(self) -> np.ndarray:
        """Close the last slot that holds events, then call the detector's ``finish()``."""
        last = -1 if self._last_t is None else self._last_t // self.slot_us
        rows = self._close_until(last + 1)
        done = getattr(self.detector, "finish", None)
        if callable(done):
            try:
                done()
            except Exception as e:
                raise PluginError(f"detector {self.spec}: finish() raised "
                                  f"{type(e).__name__}: {e}") from e
        return rows

    def _close_until(self, stop_slot: int) -> np.ndarray:
        if stop_slot <= self._next_slot:
            return np.empty(0, POLE_DTYPE)
        held = np.concatenate(self._pending) if self._pending else np.empty(0, EVENT_DTYPE)
        rows = []
        bounds = np.searchsorted(held["t"], np.arange(self._next_slot, stop_slot + 1)
                                 * self.slot_us)
        for i, k in enumerate(range(self._next_slot, stop_slot)):
            t_end = (k + 1) * self.slot_us
            slot = np.array(held[bounds[i]:bounds[i + 1]], dtype=EVENT_DTYPE)
            row = _answer_row(self._ask(slot, t_end), self.spec, t_end)
            if row is not None:
                rows.append((t_end, *row, 2))
        rest = held[bounds[-1]:]
        self._pending = [rest.copy()] if rest.size else []
        self._next_slot = stop_slot
        return np.array(rows, dtype=POLE_DTYPE)

    def _ask(self, slot: np.ndarray, t_end: int):
        try:
            return self.detector.detect(slot, t_end)
        except Exception as e:
            raise PluginError(f"detector {self.spec}: slot ending at {t_end} us: detect() "
                              f"raised {type(e).__name__}: {e}") from e
