"""Time-slot bookkeeping shared by the stages that work per slot (pole, frame baseline).

Slot ``k`` holds the items with ``k·slot ≤ t < (k+1)·slot`` µs. A stage closes a slot when an
item of a later slot arrives or when ``process(..., until=u)`` says the stream is complete
before ``u``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from eventkit.errors import EventkitError


def slot_runs(t: np.ndarray, slot_us: int) -> Iterator[tuple[int, int, int]]:
    """``(slot, start, stop)`` for each run of consecutive items in one slot.

    Examples
    --------
    >>> list(slot_runs(np.array([0, 10, 60, 61, 130]), 50))
    [(0, 0, 2), (1, 2, 4), (2, 4, 5)]
    """
    if not t.size:
        return
    k = t // slot_us
    cuts = np.flatnonzero(k[1:] != k[:-1]) + 1
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, t.size], strict=True):
        yield int(k[a]), int(a), int(b)


def check_not_before(t: np.ndarray, complete_until: int | None, where: str) -> None:
    """Refuse items earlier than a time the stream was already declared complete before."""
    if t.size and complete_until is not None and t[0] < complete_until:
        raise EventkitError(
            f"{where} at {int(t[0])} us arrived after process(until={complete_until}) said "
            "the stream was complete before that time"
        )


def advance(complete_until: int | None, until: int) -> int:
    """The later of the two completeness times (``until`` never moves it back)."""
    until = int(until)
    return until if complete_until is None else max(until, complete_until)
