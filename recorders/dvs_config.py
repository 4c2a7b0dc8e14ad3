"""Parameters of the DVS pixel (:class:`DVSConfig`) and its presets.

Part of the emulator :mod:`recorders.dvs` (docs/dvs.md, "Parameters"); import from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from eventkit.errors import ConfigError

PRESETS = ("clean", "realistic")
"""Names accepted by :meth:`DVSConfig.preset`."""


def _is_number(value) -> bool:
    return not isinstance(value, bool) and isinstance(
        value, (int, float, np.integer, np.floating))


def _check_number(name: str, value, *, minimum: float, strict: bool) -> None:
    if not _is_number(value):
        raise ConfigError(f"dvs.{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < minimum or (strict and v == minimum):
        op = ">" if strict else ">="
        raise ConfigError(f"dvs.{name}: must be finite and {op} {minimum}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class DVSConfig:
    """Parameters of the DVS pixel. The defaults are v2e's, i.e. the "realistic" preset.

    Examples
    --------
    >>> DVSConfig() == DVSConfig.preset("realistic")
    True
    >>> DVSConfig.preset("clean").refractory_us, DVSConfig.preset("clean").threshold_sigma
    (0, 0.0)
    >>> DVSConfig.preset("clean", threshold_on=0.3).threshold_on
    0.3
    """

    threshold_on: float = 0.2
    """Nominal ON threshold: log-intensity increase (ln units) per ON event (v2e paper and
    ``v2e.py --pos_thres`` default 0.2; ESIM's contrast threshold C)."""

    threshold_off: float = 0.2
    """Nominal OFF threshold: log-intensity decrease (ln units) per OFF event (v2e
    ``--neg_thres`` default 0.2)."""

    threshold_sigma: float = 0.03
    """Per-pixel threshold mismatch: each pixel's ON and OFF thresholds are drawn
    independently from N(threshold, sigma), ln units (v2e ``--sigma_thres`` default 0.03;
    ESIM's sigma_C). 0 gives every pixel the nominal thresholds."""

    threshold_min: float = 0.01
    """Drawn thresholds are clipped to at least this, ln units (v2e clamps at 0.01)."""

    cutoff_hz: float = 300.0
    """3 dB cutoff of the photoreceptor low-pass at full white (255 DN); at intensity DN the
    cutoff is ``cutoff_hz * (DN + 20) / 275``, so dark pixels are slower (v2e
    ``--cutoff_hz`` default 300 and ``rescale_intensity_frame``). 0 disables the filter."""

    lin_log_dn: float = 20.0
    """Lin-log knee in DN (0-255): below it the response is linear,
    ``DN * ln(knee) / knee``, above it ``ln(DN)`` (v2e ``lin_log``, threshold 20 DN). Must be
    above 1. A float frame's intensity 1.0 is 255 DN."""

    leak_rate_hz: float = 0.01
    """Leak: the reference drifts down at ``rate * theta_on`` per second, so a static pixel
    emits ON events at about this rate, Hz (v2e ``--leak_rate_hz`` default 0.01). 0
    disables it."""

    leak_rate_sigma_decades: float = 0.1
    """Per-pixel leak-rate mismatch: a pixel's rate is ``leak_rate_hz * 10**(s * z)``,
    z ~ N(0, 1), s this value (v2e ``noise_rate_cov_decades`` 0.1: log-normal, median
    ``leak_rate_hz``)."""

    shot_noise_rate_hz: float = 0.001
    """Shot noise: Poisson events of random polarity, this rate per pixel, Hz (v2e
    ``--shot_noise_rate_hz`` default 0.001; v2e makes it depend on intensity and threshold,
    this emulator does not). 0 disables it."""

    refractory_us: int = 500
    """Refractory period after each event, µs: crossings and shot noise during it are
    dropped; the reference stays the log intensity at the event, so a change past a
    threshold at the end of the period fires one event then (v2e ``--refractory_period``
    default 0.5 ms)."""

    random_initial_reference: bool = True
    """Start each pixel's reference a uniform random fraction of its ON threshold below the
    first frame's log intensity, so leak events start at once at a steady rate and a pixel's
    first ON event is not synchronised with its neighbours' (early v2e versions did this when
    the leak was on). False: the reference is the first frame."""

    def __post_init__(self) -> None:
        _check_number("threshold_on", self.threshold_on, minimum=0.0, strict=True)
        _check_number("threshold_off", self.threshold_off, minimum=0.0, strict=True)
        _check_number("threshold_sigma", self.threshold_sigma, minimum=0.0, strict=False)
        _check_number("threshold_min", self.threshold_min, minimum=0.0, strict=True)
        _check_number("cutoff_hz", self.cutoff_hz, minimum=0.0, strict=False)
        _check_number("lin_log_dn", self.lin_log_dn, minimum=1.0, strict=True)
        _check_number("leak_rate_hz", self.leak_rate_hz, minimum=0.0, strict=False)
        _check_number("leak_rate_sigma_decades", self.leak_rate_sigma_decades, minimum=0.0,
                      strict=False)
        _check_number("shot_noise_rate_hz", self.shot_noise_rate_hz, minimum=0.0,
                      strict=False)
        if isinstance(self.refractory_us, bool) or not isinstance(
                self.refractory_us, (int, np.integer)) or self.refractory_us < 0:
            raise ConfigError(
                f"dvs.refractory_us: expected an integer >= 0 (µs), got {self.refractory_us!r}"
            )
        if not isinstance(self.random_initial_reference, (bool, np.bool_)):
            raise ConfigError(
                "dvs.random_initial_reference: expected True or False, got "
                f"{self.random_initial_reference!r}"
            )
        for name in ("threshold_on", "threshold_off"):
            if getattr(self, name) < self.threshold_min:
                raise ConfigError(
                    f"dvs.{name}={getattr(self, name)!r} is below dvs.threshold_min="
                    f"{self.threshold_min!r}; lower threshold_min"
                )

    @classmethod
    def preset(cls, name: str, **overrides) -> DVSConfig:
        """A named configuration, optionally with some fields changed.

        Parameters
        ----------
        name : {"clean", "realistic"}
            ``"realistic"``: v2e's defaults (the field defaults above). ``"clean"``: the
            ideal pixel, as v2e's ``--dvs_params clean`` but without mismatch: nominal
            thresholds everywhere, no low-pass, no leak, no shot noise, no refractory period,
            reference = first frame. Same thresholds and lin-log knee as "realistic".
        **overrides
            Fields to change, e.g. ``threshold_on=0.3``.

        Raises
        ------
        ConfigError
            For an unknown name or field, or an invalid value.
        """
        if name == "realistic":
            fields = {}
        elif name == "clean":
            fields = dict(threshold_sigma=0.0, cutoff_hz=0.0, leak_rate_hz=0.0,
                          shot_noise_rate_hz=0.0, refractory_us=0,
                          random_initial_reference=False)
        else:
            raise ConfigError(
                f"DVSConfig.preset: unknown preset {name!r}; known: {', '.join(PRESETS)}"
            )
        fields.update(overrides)
        try:
            return cls(**fields)
        except TypeError as e:
            raise ConfigError(f"DVSConfig.preset({name!r}): {e}") from e
