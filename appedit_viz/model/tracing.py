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
import threading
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


@dataclass(frozen=True)
class Sample:
    """One look at a thread's Python stack: when, and its frames innermost first."""

    time: float
    frames: tuple[tuple[str, str, int], ...]  # (folder/file.py, function, line), innermost first
    cpu: float  # the thread's CPU seconds so far


def _short_path(filename: str) -> str:
    head, name = os.path.split(filename)
    return f"{os.path.basename(head)}/{name}"


class StackSampler:
    """Looks at one thread's Python stack every ``interval`` seconds from a daemon thread.

    Traced calls name only the handlers wrapped in ``TRACE.call``; a sample names
    whatever the thread runs, Qt paint events and untraced slots included. A call
    into C that holds the GIL keeps the sampler out until it returns: the sample
    after such a gap is charged the gap's time, so the frame that made the call
    (still on the stack, or just returned to) carries it.
    """

    def __init__(self, thread_id: int | None = None, interval: float = 0.003,
                 keep: int = 40_000) -> None:
        self.thread_id = threading.main_thread().ident if thread_id is None else thread_id
        self.interval = interval
        self.samples: deque[Sample] = deque(maxlen=keep)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="stack-sampler",
                                            daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _run(self) -> None:
        clock = time.pthread_getcpuclockid(self.thread_id)
        while not self._stop.wait(self.interval):
            frame = sys._current_frames().get(self.thread_id)
            frames = []
            while frame is not None and len(frames) < 60:
                frames.append((_short_path(frame.f_code.co_filename), frame.f_code.co_name,
                               frame.f_lineno))
                frame = frame.f_back
            self.samples.append(Sample(time.perf_counter(), tuple(frames),
                                       time.clock_gettime(clock)))

    def hot_stacks(self, start: float, end: float, top: int = 4, depth: int = 4,
                   keep: Callable[[str], bool] | None = None) -> list[tuple[float, str]]:
        """Where the thread spent [start, end]: up to ``top`` (seconds, cpu seconds,
        "outer > inner"), most time first, each the ``depth`` innermost frames whose path
        ``keep`` accepts (all by default), the innermost with its line. Time outside
        any kept frame is "(no Python frame)": C++ work of the event loop (layout,
        painting, compositing the window) when its CPU time is close to its wall time,
        waiting (for the GIL, the display) when it is not."""
        weights: dict[str, list[float]] = {}
        last, last_cpu = start, None
        for sample in list(self.samples):
            if sample.time <= start:
                last_cpu = sample.cpu
                continue
            frames = [f for f in sample.frames if keep is None or keep(f[0])][:depth]
            names = [f"{path}:{fn}" for path, fn, _ in frames]
            if frames:
                names[0] += f":{frames[0][2]}"
            key = " > ".join(reversed(names)) or "(no Python frame)"
            w = weights.setdefault(key, [0.0, 0.0])
            w[0] += min(sample.time, end) - last
            w[1] += 0.0 if last_cpu is None else sample.cpu - last_cpu
            last, last_cpu = sample.time, sample.cpu
            if sample.time >= end:
                break
        ranked = sorted(((w, c, k) for k, (w, c) in weights.items()), reverse=True)
        return ranked[:top]

    def longest_gap(self, start: float, end: float) -> float:
        """The longest time in [start, end] between two samples: the sampler waits for
        the GIL, so a gap far above ``interval`` means some thread held it that long."""
        times = [start, *(s.time for s in list(self.samples) if start < s.time < end), end]
        return max(b - a for a, b in zip(times, times[1:], strict=False))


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
