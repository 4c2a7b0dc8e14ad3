"""The stage protocol shared by the online loop and offline replay.

A stage holds a frozen config and an explicit state made by :meth:`Stage.reset`. Feeding a
stream whole or cut into chunks gives identical outputs:

>>> from eventkit.snn import HoughSNN
>>> from eventkit.synthetic import moving_edges_with_noise
>>> events = moving_edges_with_noise(20_000, rng=0)
>>> stage = HoughSNN()
>>> whole = np.concatenate([stage.process(events), stage.finish()])
>>> stage.reset()                                  # the same as a new HoughSNN()
>>> chunks = np.array_split(events, 7)
>>> out = np.concatenate([stage.process(c) for c in chunks] + [stage.finish()])
>>> out.tobytes() == whole.tobytes()
True

``process`` never modifies its input and returns arrays that share no memory with the
state.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class Stage(Protocol):
    """What every processing stage provides."""

    config: Any

    def reset(self) -> None:
        """Return to the state of a freshly built stage."""

    def process(self, chunk: np.ndarray) -> np.ndarray:
        """Consume one chunk of input, return the outputs it completes.

        Stages that group their input into time slots (pole, frame baseline) also take
        ``until=t``: the stream is complete before ``t`` µs, so slots ending by then close.
        """

    def finish(self) -> np.ndarray:
        """Signal the end of the stream, return whatever outputs were still pending."""
