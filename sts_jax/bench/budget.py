"""A benchmark run against the clock: a :class:`Deadline`, and a :class:`Session` that runs each measurement
into its slot of the results, saving the document after each one.

A run that is out of time or stopped from outside still says what it measured and what it did not: every
planned slot starts as :data:`NOT_MEASURED`; a measurement about to start marks its slot :data:`UNFINISHED`
and the document is saved, so a process killed mid-measurement leaves that mark; a finished one replaces it
with its result, and with ``keep_going`` a failed one with ``"failed: <error>"``. A measurement is never cut
short: the deadline only stops new ones from starting (and extra timed repeats, see
:func:`sts_jax.bench.measure.time_compiled`), so the caller's hard limit must leave room for the last one.
Times are wall clock in s.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable, MutableMapping
from typing import Any, TypeGuard

NOT_MEASURED = "not measured: deadline"
"""A planned measurement that did not start before the deadline (or before the process was stopped)."""

UNFINISHED = "not measured: started, did not finish"
"""The mark of a measurement in flight: left in the file if the process was stopped during it."""

FAILED = "failed"
"""Prefix of a measurement that raised (with ``keep_going``): ``"failed: <type>: <message>"``."""


def measured(slot: Any) -> TypeGuard[dict[str, Any]]:
    """Whether a slot holds a result (a dict) rather than one of the marks above (a string)."""
    return isinstance(slot, dict)


class Deadline:
    """A wall-clock end, ``seconds`` after construction (``None``: no end).

    Args:
        seconds: Seconds from now; ``None`` never passes.
    """

    def __init__(self, seconds: float | None = None) -> None:
        self.start = time.monotonic()
        self.seconds = seconds

    @property
    def elapsed(self) -> float:
        """Seconds since construction."""
        return time.monotonic() - self.start

    @property
    def left(self) -> float:
        """Seconds until the end (``inf`` without one; negative once passed)."""
        return math.inf if self.seconds is None else self.seconds - self.elapsed

    def passed(self) -> bool:
        """Whether the end has come."""
        return self.left <= 0.0


def plan(slots: MutableMapping[str, Any], keys: Iterable[str]) -> MutableMapping[str, Any]:
    """Mark every key of ``slots`` not yet measured :data:`NOT_MEASURED` (the plan a run starts from).

    Args:
        slots: A dict of the results document.
        keys: The measurements planned there.

    Returns:
        ``slots``.
    """
    for k in keys:
        if not measured(slots.get(k)):
            slots[k] = NOT_MEASURED
    return slots


def _no_save() -> None:
    return None


@dataclasses.dataclass
class Session:
    """The state a benchmark run shares across its sections.

    Attributes:
        deadline: When no new measurement may start.
        save: Writes the results document as it is now (called before and after every measurement).
        keep_going: Record a measurement that raises as ``"failed: ..."`` and go on (else re-raise).
    """

    deadline: Deadline = dataclasses.field(default_factory=Deadline)
    save: Callable[[], None] = _no_save
    keep_going: bool = False

    def attempt(self, slots: MutableMapping[str, Any], key: str, measure: Callable[[], Any]) -> Any:
        """Run ``measure()`` into ``slots[key]`` unless the deadline has passed.

        Args:
            slots: Where the result goes (a dict of the results document).
            key: Its key there.
            measure: The measurement; returns the slot's value (a dict, for :func:`measured`).

        Returns:
            The new value of the slot: the result, or the mark (:data:`NOT_MEASURED`, ``"failed: ..."``).
        """
        if self.deadline.passed():
            slots[key] = NOT_MEASURED
            return slots[key]
        slots[key] = f"{UNFINISHED} (started {self.deadline.elapsed:.0f} s into the run)"
        self.save()
        try:
            slots[key] = measure()
        except Exception as e:
            if not self.keep_going:
                raise
            slots[key] = f"{FAILED}: {type(e).__name__}: {str(e)[:400]}"
        self.save()
        return slots[key]
