"""The perception chain of the paper, as one object run online and offline.

Events → spiking Hough network (or the OpenCV frame baseline) → pole detector → depth
estimator → controller. The closed-loop recorder feeds it while simulating; replay feeds it
from a file; both get the same outputs, group by group (``snn`` or ``framehough``, ``pole``,
``depth``, ``control``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from eventkit.camera import DVS128, Camera
from eventkit.errors import ConfigError
from eventkit.events import EVENT_DTYPE, SPIKE_DTYPE
from eventkit.perception.control import (
    CONTROL_DTYPE,
    ControlConfig,
    Controller,
    HeadHistory,
    control_inputs,
)
from eventkit.perception.depth import DEPTH_DTYPE, DepthConfig, DepthEstimator
from eventkit.perception.framehough import FRAME_LINE_DTYPE, FrameHough, FrameHoughConfig
from eventkit.perception.lines import LINE_ROW_DTYPE
from eventkit.perception.plugin import PluginPoles, is_plugin, provenance
from eventkit.perception.pole.config import PoleConfig
from eventkit.perception.pole.detector import POLE_DTYPE, PoleDetector
from eventkit.perception.snn import HoughSNN, SNNConfig
from eventkit.perception.stage import DETECTORS

STAGES = ("snn", "pole", "depth", "control")
"""The chain's stages in order; running one runs all before it."""

GROUP_DTYPES = {"snn": SPIKE_DTYPE, "framehough": FRAME_LINE_DTYPE, "lines": LINE_ROW_DTYPE,
                "pole": POLE_DTYPE, "depth": DEPTH_DTYPE, "control": CONTROL_DTYPE}
"""Output group of each stage and the dtype of its rows."""


@dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """Which detector and how far the chain runs."""

    detector: str = "snn"
    """``snn`` (the paper's network), ``opencv`` (frame-based baseline, ours), or a plugin:
    ``MODULE:NAME`` or an installed ``eventkit.detectors`` entry point (docs/benchmark.md),
    whose parameters are the ``detector`` section."""
    last_stage: str = "control"
    """Last stage to run (``snn``, ``pole``, ``depth``, ``control``)."""
    lines: bool = False
    """Also emit the lines the pole detector works from (group ``lines``,
    :data:`~eventkit.perception.lines.LINE_ROW_DTYPE`; ``replay --stage lines`` and
    ``all``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.detector, str) or not self.detector:
            raise ConfigError(f"perception.detector={self.detector!r}: choose from "
                              f"{DETECTORS} or name a plugin MODULE:NAME")
        if self.last_stage not in STAGES:
            raise ConfigError(
                f"perception.last_stage={self.last_stage!r}: choose from {STAGES}")


def default_configs() -> dict:
    """Every stage's default configuration (the camera is not among them: the chain is
    handed one, :class:`Perception`)."""
    return {
        "perception": PerceptionConfig(),
        "detector": {},
        "snn": SNNConfig(),
        "framehough": FrameHoughConfig(),
        "pole": PoleConfig(),
        "depth": DepthConfig(),
        "control": ControlConfig(),
    }


class Perception:
    """The chain of stages; ``process`` returns each stage's new rows by group name.

    Parameters
    ----------
    configs : mapping
        ``{section: config}`` as from :func:`default_configs` (and ``--set`` overrides).
    camera : Camera, optional
        The sensor (size, field of view), handed to every stage; by default the DVS128.

    Examples
    --------
    >>> from eventkit.synthetic import pole_pair
    >>> p = Perception(default_configs())
    >>> ev = pole_pair(64, 8, n_events=4000, duration_us=100_000, rng=0)
    >>> out = p.process(ev, until=100_000)
    >>> sorted(out), len(out["pole"])
    (['control', 'depth', 'pole', 'snn'], 2)
    """

    def __init__(self, configs: Mapping[str, Any], *, camera: Camera | None = None):
        self.camera = camera = camera if camera is not None else DVS128
        width, height = camera.width, camera.height
        self.configs = dict(configs)
        cfg: PerceptionConfig = self.configs["perception"]
        self.plugin = is_plugin(cfg.detector)
        self.detector_group = {"snn": "snn", "opencv": "framehough"}.get(cfg.detector)
        depth = STAGES.index(cfg.last_stage)
        if self.plugin:  # the plugin answers poles itself: no line stage
            self._lines = None
            self._pole = PluginPoles(cfg.detector, width=width, height=height,
                                     params=self.configs.get("detector", {}),
                                     slot_us=self.configs["pole"].slot_us)
        else:
            self._lines = (HoughSNN(self.configs["snn"], width=width, height=height)
                           if cfg.detector == "snn"
                           else FrameHough(self.configs["framehough"], camera=camera))
            self._pole = (PoleDetector(self.configs["pole"], camera=camera,
                                       keep_lines=cfg.lines) if depth >= 1 else None)
        self._depth = (DepthEstimator(self.configs["depth"], camera=camera) if depth >= 2
                       else None)
        self._control = (Controller(self.configs["control"], camera=camera) if depth >= 3
                         else None)
        self._head = HeadHistory()

    @property
    def detector_provenance(self) -> dict[str, Any]:
        """What made the poles (:func:`eventkit.perception.plugin.provenance`)."""
        spec = self.configs["perception"].detector
        return provenance(spec, self.configs.get("detector", {}) if self.plugin else {})

    @property
    def groups(self) -> list[str]:
        """Output groups this chain writes, in order."""
        cfg = self.configs["perception"]
        names = [self.detector_group, "pole", "depth", "control"]
        n = STAGES.index(cfg.last_stage) + 1
        out = [g for g in names[:max(n, 2 if self.plugin else 1)] if g is not None]
        if cfg.lines and not self.plugin and n >= 2:
            out.insert(1, "lines")
        return out

    def reset(self) -> None:
        """Reset every stage."""
        for stage in (self._lines, self._pole, self._depth, self._control):
            if stage is not None:
                stage.reset()
        self._head = HeadHistory()

    def process(self, events: np.ndarray, *, until: int | None = None, head_t_us=None,
                head_angle_rad=None) -> dict[str, np.ndarray]:
        """Feed a chunk of events; ``until``: the stream is complete before this time (µs).

        ``head_t_us``/``head_angle_rad``: head-angle samples for the camera offset (Eq. 5);
        without them the camera offset is 0.
        """
        lines = self.detect(events, until=until)
        return self.downstream(lines, events, until=until, head_t_us=head_t_us,
                               head_angle_rad=head_angle_rad)

    def detect(self, events: np.ndarray, *, until: int | None = None) -> np.ndarray:
        """The line detector's part of :meth:`process`: its new rows for ``events``.

        It shares no state with :meth:`downstream`, so the two may run in two threads, one
        chunk apart (as replay does), and give what :meth:`process` gives."""
        if self._lines is None:
            return events  # a plugin: its stage (in downstream) takes the events
        if self.detector_group == "snn":
            return self._lines.process(events)
        return self._lines.process(events, until=until)

    def downstream(self, lines: np.ndarray, events: np.ndarray, *, until: int | None = None,
                   head_t_us=None, head_angle_rad=None) -> dict[str, np.ndarray]:
        """The rest of :meth:`process`: ``lines`` from :meth:`detect` of ``events``."""
        return self._downstream(lines, until, head_t_us, head_angle_rad, events=events)

    def finish(self, *, head_t_us=None, head_angle_rad=None) -> dict[str, np.ndarray]:
        """End of stream: flush every stage and return the remaining rows."""
        last = np.empty(0, EVENT_DTYPE) if self._lines is None else self._lines.finish()
        return self._downstream(last, None, head_t_us, head_angle_rad, final=True)

    def _downstream(self, lines, until, head_t, head_angle, final=False, events=None) -> dict:
        out = {} if self._lines is None else {self.detector_group: lines}
        if self._pole is None:
            return out
        if self._lines is None:
            poles = self._pole.process(lines, until=until)
        else:
            poles = self._pole.process(lines, until=until, events=events)
        if final:
            poles = np.concatenate([poles, self._pole.finish()])
        if getattr(self._pole, "keep_lines", False):
            out["lines"] = self._pole.take_lines()
        out["pole"] = poles
        if self._depth is None:
            return out
        depths = self._depth.process(poles)
        out["depth"] = depths
        if self._control is not None:
            self._head.extend(head_t, head_angle)
            lag_us = int(round(self._control.config.model_lag_s * 1e6))
            inputs = control_inputs(poles, depths, self._head.t, self._head.angle,
                                    lag_us=lag_us)
            out["control"] = self._control.process(inputs, until=until)
        return out
