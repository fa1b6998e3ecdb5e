"""Which handler froze the window: slow GUI-thread slices, named and timed (no Qt).

Set ``APPEDIT_VIZ_TRACE_SLOW=<ms>`` and every traced call that takes at least
that long (document and scheduler signal callbacks, job outcome handlers,
the views' timer slots) is printed to stderr with its duration, e.g.::

    appedit-viz: slow 143 ms (cpu 41 ms): influence -> ModelView.refresh

Nested calls are printed too (innermost first, indented by depth), so the
slow part of a slow handler is visible. The last slices are kept in
``TRACE.recent`` whether or not they are printed, so a latency probe can say
what ran during a stall it measured. The thread's CPU time is given next to
the wall time: on a loaded machine the two part, and the CPU time is the
call's own cost. Off (the default), a traced call costs one attribute test.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

ENV = "APPEDIT_VIZ_TRACE_SLOW"
KEEP = 512  # slices remembered for a probe


@dataclass(frozen=True)
class Slice:
    """One traced call: when it started (perf_counter), how long it took, what it was."""

    start: float
    seconds: float
    name: str
    depth: int
    cpu: float = 0.0  # the calling thread's CPU seconds in it


class SlowTrace:
    """Times traced calls while enabled; prints those over ``threshold`` seconds."""

    def __init__(self, threshold: float | None = None, stream=None) -> None:
        self.threshold = threshold  # None: off; 0: record everything, print nothing
        self.stream = stream
        self.record_from = 0.0  # slices shorter than this are not kept in ``recent``
        self.recent: deque[Slice] = deque(maxlen=KEEP)
        self._depth = 0

    @property
    def enabled(self) -> bool:
        return self.threshold is not None

    def enable(self, threshold: float | None, record_from: float = 0.0) -> None:
        """Trace from now on (``threshold`` None: off again); keep slices >= ``record_from``."""
        self.threshold = threshold
        self.record_from = record_from

    def call(self, name: str | Callable[[], str], fn: Callable[..., Any], *args: Any,
             **kwargs: Any) -> Any:
        """``fn(*args, **kwargs)``, timed when tracing; ``name`` may be a callable (lazy)."""
        if self.threshold is None:
            return fn(*args, **kwargs)
        self._depth += 1
        c0, t0 = time.thread_time(), time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds = time.perf_counter() - t0
            cpu = time.thread_time() - c0
            self._depth -= 1
            if seconds >= self.record_from:
                label = name() if callable(name) else name
                self.recent.append(Slice(t0, seconds, label, self._depth, cpu))
                if self.threshold and seconds >= self.threshold:
                    print(f"appedit-viz: slow {seconds * 1000:.0f} ms (cpu {cpu * 1000:.0f} ms):"
                          f" {'  ' * self._depth}{label}", file=self.stream or sys.stderr)

    def during(self, start: float, end: float) -> list[Slice]:
        """Kept slices that overlap [start, end] (perf_counter seconds), oldest first."""
        return [s for s in self.recent if s.start < end and s.start + s.seconds > start]


def callable_name(fn: Callable[..., Any]) -> str:
    """``Class.method`` or the function's qualified name, for a trace line."""
    name = getattr(fn, "__qualname__", None) or type(fn).__name__
    return name.replace(".<locals>", "")


def traced(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` wrapped so that each call goes through ``TRACE.call`` under ``name``."""
    def call(*args: Any, **kwargs: Any) -> Any:
        return TRACE.call(name, fn, *args, **kwargs)
    call.__qualname__ = name
    return call


def _threshold_from_env() -> float | None:
    raw = os.environ.get(ENV, "").strip()
    if not raw:
        return None
    try:
        ms = float(raw)
    except ValueError:
        print(f"appedit-viz: {ENV}={raw!r} is not a number of milliseconds; tracing off",
              file=sys.stderr)
        return None
    return max(ms, 0.0) / 1000.0 if ms > 0 else None


TRACE = SlowTrace(_threshold_from_env())
