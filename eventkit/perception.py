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

from eventkit.camera import Camera
from eventkit.control import (
    CONTROL_DTYPE,
    ControlConfig,
    Controller,
    HeadHistory,
    control_inputs,
)
from eventkit.depth import DEPTH_DTYPE, DepthConfig, DepthEstimator
from eventkit.errors import ConfigError
from eventkit.events import SPIKE_DTYPE
from eventkit.framehough import FRAME_LINE_DTYPE, FrameHough, FrameHoughConfig
from eventkit.pole import POLE_DTYPE, PoleConfig, PoleDetector
from eventkit.snn import HoughSNN, SNNConfig

STAGES = ("snn", "pole", "depth", "control")
"""The chain's stages in order; running one runs all before it."""

DETECTORS = ("snn", "opencv")
"""Line detectors: the spiking Hough network, or the frame-based OpenCV baseline."""

GROUP_DTYPES = {"snn": SPIKE_DTYPE, "framehough": FRAME_LINE_DTYPE, "pole": POLE_DTYPE,
                "depth": DEPTH_DTYPE, "control": CONTROL_DTYPE}
"""Output group of each stage and the dtype of its rows."""


@dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """Which detector and how far the chain runs."""

    detector: str = "snn"
    """``snn`` (the paper's network) or ``opencv`` (frame-based baseline, ours)."""
    last_stage: str = "control"
    """Last stage to run (``snn``, ``pole``, ``depth``, ``control``)."""

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise ConfigError(f"perception.detector={self.detector!r}: choose from {DETECTORS}")
        if self.last_stage not in STAGES:
            raise ConfigError(
                f"perception.last_stage={self.last_stage!r}: choose from {STAGES}")


def default_configs(width: int = 128, height: int = 128, fov_deg: float = 65.0) -> dict:
    """Every stage's default configuration for a ``width`` x ``height`` sensor."""
    camera = Camera(width=width, height=height, fov_deg=fov_deg)
    return {
        "perception": PerceptionConfig(),
        "snn": SNNConfig(),
        "framehough": FrameHoughConfig(sensor_width=width, sensor_height=height),
        "pole": PoleConfig.for_camera(camera),
        "depth": DepthConfig(fov_deg=fov_deg, sensor_width=width),
        "control": ControlConfig(fov_deg=fov_deg, width=width),
    }


class Perception:
    """The chain of stages; ``process`` returns each stage's new rows by group name.

    Parameters
    ----------
    configs : mapping
        ``{section: config}`` as from :func:`default_configs` (and ``--set`` overrides).
    width, height : int
        Sensor size, px.

    Examples
    --------
    >>> from eventkit.synthetic import pole_pair
    >>> p = Perception(default_configs())
    >>> ev = pole_pair(64, 8, n_events=4000, duration_us=100_000, rng=0)
    >>> out = p.process(ev, until=100_000)
    >>> sorted(out), len(out["pole"])
    (['control', 'depth', 'pole', 'snn'], 2)
    """

    def __init__(self, configs: Mapping[str, Any], *, width: int = 128, height: int = 128):
        self.configs = dict(configs)
        cfg: PerceptionConfig = self.configs["perception"]
        self.detector_group = "snn" if cfg.detector == "snn" else "framehough"
        if cfg.detector == "snn":
            self._lines = HoughSNN(self.configs["snn"], width=width, height=height)
        else:
            self._lines = FrameHough(self.configs["framehough"])
        depth = STAGES.index(cfg.last_stage)
        self._pole = PoleDetector(self.configs["pole"]) if depth >= 1 else None
        self._depth = DepthEstimator(self.configs["depth"]) if depth >= 2 else None
        self._control = Controller(self.configs["control"]) if depth >= 3 else None
        self._head = HeadHistory()

    @property
    def groups(self) -> list[str]:
        """Output groups this chain writes, in order."""
        names = [self.detector_group, "pole", "depth", "control"]
        n = STAGES.index(self.configs["perception"].last_stage) + 1
        return names[:n]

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
        if self.detector_group == "snn":
            return self._lines.process(events)
        return self._lines.process(events, until=until)

    def downstream(self, lines: np.ndarray, events: np.ndarray, *, until: int | None = None,
                   head_t_us=None, head_angle_rad=None) -> dict[str, np.ndarray]:
        """The rest of :meth:`process`: ``lines`` from :meth:`detect` of ``events``."""
        return self._downstream(lines, until, head_t_us, head_angle_rad, events=events)

    def finish(self, *, head_t_us=None, head_angle_rad=None) -> dict[str, np.ndarray]:
        """End of stream: flush every stage and return the remaining rows."""
        out = self._downstream(self._lines.finish(), None, head_t_us, head_angle_rad,
                               final=True)
        return out

    def _downstream(self, lines, until, head_t, head_angle, final=False, events=None) -> dict:
        out = {self.detector_group: lines}
        if self._pole is None:
            return out
        poles = self._pole.process(lines, until=until, events=events)
        if final:
            poles = np.concatenate([poles, self._pole.finish()])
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
