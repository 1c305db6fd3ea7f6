"""Stage clocks for studies: each stage's wall time and the part of it JAX spent compiling.

A :class:`Clock` marks the end of each stage of a study. Beside the wall time (s) it measures each stage's
**compile time**: the seconds in which JAX traced a function to a jaxpr, lowered it to an XLA module or
compiled it (or loaded it from the persistent compilation cache), from JAX's own monitoring events
(``jax.monitoring`` time spans ``/jax/core/compile/jaxpr_trace_duration``,
``.../jaxpr_to_mlir_module_duration``, ``.../backend_compile_duration``). Nested spans (a jitted function
traced inside another's trace) count once: the compile time of a stage is the length of the union of the
spans, clipped to the stage. What is left, ``execute_s = wall_s - compile_s``, is running the compiled
programs plus everything in Python (designs, figures, bookkeeping). The same three numbers are the
benchmark's ``stage_times_s`` (:mod:`sts_jax.bench.report`).
"""

from __future__ import annotations

import threading
import time

import jax

COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)
"""The JAX monitoring events whose time spans count as compiling."""

_spans: list[tuple[float, float]] = []  # (start, end) of every compile span so far, time.time() s
_lock = threading.Lock()
_listening = False


def _on_span(event: str, start_time: float, end_time: float, **_: object) -> None:
    if event in COMPILE_EVENTS:
        with _lock:
            _spans.append((start_time, end_time))


def _listen() -> None:
    """Register the span listener once per process."""
    global _listening
    with _lock:
        if not _listening:
            jax.monitoring.register_event_time_span_listener(_on_span)
            _listening = True


def compile_seconds(start: float, end: float) -> float:
    """Seconds of ``[start, end]`` (``time.time()`` s) covered by at least one compile span."""
    with _lock:
        inside = sorted((max(s, start), min(e, end)) for s, e in _spans if e > start and s < end)
    total, reach = 0.0, start
    for s, e in inside:
        if e > reach:
            total += e - max(s, reach)
            reach = e
    return total


class Clock:
    """Wall-time and compile-time marks of a study's stages (s), for its summary.

    ``marks`` maps each stage (``"<name>_s"``) to its wall time; :meth:`stage_times` gives each stage's
    ``wall_s``, ``compile_s`` and ``execute_s`` (see the module docstring).
    """

    def __init__(self) -> None:
        _listen()
        self.t0 = self.last = time.perf_counter()
        self._wall0 = self._wall_last = time.time()
        self.marks: dict[str, float] = {}
        self._compile: dict[str, float] = {}

    def mark(self, name: str) -> float:
        """Record the time since the previous mark under ``name``; return its wall time."""
        now, wall_now = time.perf_counter(), time.time()
        self.marks[name] = round(now - self.last, 3)
        self._compile[name] = round(compile_seconds(self._wall_last, wall_now), 3)
        self.last, self._wall_last = now, wall_now
        return self.marks[name]

    def total(self) -> float:
        """Seconds since the clock started."""
        return round(time.perf_counter() - self.t0, 3)

    def wall_times(self) -> dict[str, float]:
        """Every mark's wall time so far and ``"total_s"`` (a summary's ``wall_time_s``)."""
        return {**self.marks, "total_s": self.total()}

    def stage_times(self) -> dict[str, dict[str, float]]:
        """``{stage: {"wall_s", "compile_s", "execute_s"}}`` of every mark so far, and ``"total_s"``: the
        clock's whole span so far (its wall, compile and the rest)."""
        out = {name: _split(w, self._compile[name]) for name, w in self.marks.items()}
        out["total_s"] = _split(self.total(), round(compile_seconds(self._wall0, time.time()), 3))
        return out


def _split(wall: float, compile_s: float) -> dict[str, float]:
    return {"wall_s": wall, "compile_s": compile_s, "execute_s": round(max(wall - compile_s, 0.0), 3)}
