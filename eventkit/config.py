"""Stage configurations: ``--set KEY=VALUE`` overrides and JSON round trips.

Every stage has a frozen, keyword-only dataclass config. A pipeline's configuration is a
mapping ``{section: config}`` (``{"snn": SNNConfig(...), "pole": PoleConfig(...)}``); a key
``snn.threshold`` names the field ``threshold`` of section ``snn``. A section that is a plain
dict (``detector``: a plugin detector's parameters) takes any key.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from eventkit.errors import ConfigError


def _is_number(v: Any) -> bool:
    """A Python or NumPy int or float; booleans are not numbers."""
    return not isinstance(v, bool) and isinstance(v, int | float | np.number)


def check_numbers(section: str, config: Any, names: Iterable[str], *,
                  minimum: float | None = 0.0, strict: bool = False) -> None:
    """Raise :class:`ConfigError` unless each named field of ``config`` is a finite number
    at least ``minimum`` (above it with ``strict``); booleans are not numbers.

    ``minimum=None``: any number, NaN and infinities included (``must be a number``), for
    fields whose range is checked apart.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> check_numbers("depth", SimpleNamespace(a=0.0, b=2), ["a", "b"])
    >>> check_numbers("depth", SimpleNamespace(a=0.0), ["a"], strict=True)
    Traceback (most recent call last):
    ...
    eventkit.errors.ConfigError: depth.a=0.0: must be a number > 0
    >>> check_numbers("pole", SimpleNamespace(row=float("nan")), ["row"], minimum=None)
    >>> check_numbers("pole", SimpleNamespace(row="64"), ["row"], minimum=None)
    Traceback (most recent call last):
    ...
    eventkit.errors.ConfigError: pole.row='64': must be a number
    """
    for name in names:
        v = getattr(config, name)
        if minimum is None:
            if not _is_number(v):
                raise ConfigError(f"{section}.{name}={v!r}: must be a number")
            continue
        number = _is_number(v) and math.isfinite(v)
        if not (number and (v > minimum if strict else v >= minimum)):
            raise ConfigError(f"{section}.{name}={v!r}: must be a number "
                              f"{'>' if strict else '>='} {minimum:g}")


def check_ints(section: str, config: Any, names: Iterable[str], *, minimum: int = 0) -> None:
    """Raise :class:`ConfigError` unless each named field of ``config`` is an integer
    (Python or NumPy; booleans are not integers) at least ``minimum``.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> check_ints("framehough", SimpleNamespace(a=3, b=np.int64(1)), ["a", "b"], minimum=1)
    >>> check_ints("framehough", SimpleNamespace(a=2.0), ["a"], minimum=1)
    Traceback (most recent call last):
    ...
    eventkit.errors.ConfigError: framehough.a=2.0: must be an integer >= 1
    >>> check_ints("depth", SimpleNamespace(a=True), ["a"])
    Traceback (most recent call last):
    ...
    eventkit.errors.ConfigError: depth.a=True: must be an integer >= 0
    """
    for name in names:
        v = getattr(config, name)
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < minimum:
            raise ConfigError(f"{section}.{name}={v!r}: must be an integer >= {minimum}")


def check_bools(section: str, config: Any, names: Iterable[str]) -> None:
    """Raise :class:`ConfigError` unless each named field of ``config`` is ``True`` or
    ``False`` (a Python bool: 0, 1 and NumPy booleans are refused).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> check_bools("pole", SimpleNamespace(single_edge=True), ["single_edge"])
    >>> check_bools("pole", SimpleNamespace(single_edge=1), ["single_edge"])
    Traceback (most recent call last):
    ...
    eventkit.errors.ConfigError: pole.single_edge=1: must be true or false
    """
    for name in names:
        v = getattr(config, name)
        if not isinstance(v, bool):
            raise ConfigError(f"{section}.{name}={v!r}: must be true or false")


def parse_set(item: str) -> tuple[str, str, str]:
    """Split ``"section.field=value"`` into its three parts.

    Examples
    --------
    >>> parse_set("snn.threshold=30")
    ('snn', 'threshold', '30')
    """
    key, sep, value = item.partition("=")
    section, dot, field = key.strip().partition(".")
    if not sep or not dot or not section or not field:
        raise ConfigError(f"--set {item!r}: expected SECTION.FIELD=VALUE, e.g. snn.threshold=30")
    return section, field, value.strip()


def _convert(value: str, kind: Any, key: str) -> Any:
    kind = typing.get_origin(kind) or kind
    try:
        if kind is bool:
            low = value.lower()
            if low not in ("1", "0", "true", "false", "yes", "no", "on", "off"):
                raise ValueError(value)
            return low in ("1", "true", "yes", "on")
        if kind in (int, float, str):
            return kind(value)
        if kind is typing.Literal:
            return value
    except ValueError as e:
        raise ConfigError(f"--set {key}={value}: not a valid {kind.__name__}") from e
    try:
        return json.loads(value)
    except json.JSONDecodeError as e:
        raise ConfigError(f"--set {key}={value}: not valid JSON ({e.msg} at character "
                          f"{e.pos}); write e.g. [1, 2] or {{\"name\": 1}}") from e


def _nested(current: Any, value: Any) -> Any:
    """A field that is itself a config (``sim.cpg``): ``value`` is a JSON object of some of
    its fields, replaced in ``current``."""
    known = field_types(type(current))
    if not isinstance(value, dict):
        raise ConfigError(f"expected a JSON object of {type(current).__name__} fields, e.g. "
                          f"{{\"{next(iter(known))}\": ...}}")
    unknown = sorted(set(value) - set(known))
    if unknown:
        raise ConfigError(f"{type(current).__name__} has no parameter {unknown[0]!r}; "
                          f"known: {', '.join(sorted(known))}")
    return dataclasses.replace(current, **value)


def _free_value(value: str) -> Any:
    """A free-form section's value: JSON where it parses (``3``, ``true``, ``[1, 2]``), else
    the text itself.

    Examples
    --------
    >>> _free_value("3"), _free_value("0.5"), _free_value("true"), _free_value("fast")
    (3, 0.5, True, 'fast')
    """
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def field_types(config_cls: type) -> dict[str, Any]:
    """Map each field name of a config dataclass to its resolved type."""
    hints = typing.get_type_hints(config_cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(config_cls)}


def apply_overrides(configs: Mapping[str, Any], items: Iterable[str]) -> dict[str, Any]:
    """Return new configs with ``--set`` overrides applied (the inputs stay unchanged).

    Raises
    ------
    ConfigError
        If a section or field is unknown or a value does not parse; the message lists what
        exists.
    """
    out = dict(configs)
    for item in items:
        section, name, value = parse_set(item)
        if section not in out:
            raise ConfigError(
                f"--set {item}: unknown section {section!r}; known: {', '.join(sorted(out))}"
            )
        if isinstance(out[section], Mapping):  # free-form: a plugin's own parameters
            out[section] = {**out[section], name: _free_value(value)}
            continue
        types = field_types(type(out[section]))
        if name not in types:
            raise ConfigError(
                f"--set {item}: {section} has no parameter {name!r}; "
                f"known: {', '.join(sorted(types))}"
            )
        converted = _convert(value, types[name], f"{section}.{name}")
        try:
            if dataclasses.is_dataclass(types[name]):
                converted = _nested(getattr(out[section], name), converted)
            out[section] = dataclasses.replace(out[section], **{name: converted})
        except (TypeError, ValueError, ArithmeticError) as e:  # a check in __post_init__
            raise ConfigError(f"--set {item}: {e}") from e
    return out


def from_jsonable(defaults: Mapping[str, Any], stored: Mapping[str, Any]) -> dict[str, Any]:
    """Rebuild configs from a stored ``config`` JSON, section by section, over ``defaults``.

    Sections and fields the defaults do not know are ignored (a file written by another
    version); fields the file does not have keep their defaults.
    """
    out = dict(defaults)
    for section, config in defaults.items():
        values = stored.get(section)
        if isinstance(config, Mapping) and isinstance(values, Mapping):
            out[section] = dict(values)  # free-form: taken as stored
            continue
        if not isinstance(values, Mapping) or not dataclasses.is_dataclass(config):
            continue
        known = {f.name for f in dataclasses.fields(config)}
        try:
            out[section] = dataclasses.replace(
                config, **{k: v for k, v in values.items() if k in known})
        except (TypeError, ValueError) as e:
            raise ConfigError(f"stored configuration of {section!r} is invalid: {e}") from e
    return out


def to_jsonable(configs: Mapping[str, Any]) -> dict[str, Any]:
    """Turn ``{section: dataclass}`` into plain dicts, for the ``config`` attribute."""
    return {k: dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
            for k, v in configs.items()}


def dumps(configs: Mapping[str, Any]) -> str:
    """JSON text of a configuration mapping, keys sorted, for storing in files."""
    return json.dumps(to_jsonable(configs), sort_keys=True)
