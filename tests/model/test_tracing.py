"""APPEDIT_VIZ_TRACE_SLOW: slow handlers named and timed, nothing when off."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time

import pytest

from appedit_viz.model.events import Signal
from appedit_viz.model.tracing import TRACE, SlowTrace, traced


@pytest.fixture
def trace():
    saved = TRACE.threshold, TRACE.record_from, TRACE.stream
    TRACE.stream = io.StringIO()
    TRACE.recent.clear()
    yield TRACE
    TRACE.threshold, TRACE.record_from, TRACE.stream = saved
    TRACE.recent.clear()


class Slow:
    def handler(self, seconds: float) -> None:
        time.sleep(seconds)


def test_a_slow_signal_callback_is_printed_with_its_signal_and_method(trace):
    trace.enable(0.02)
    sig = Signal("influence")
    sig.connect(Slow().handler)
    sig.connect(lambda _s: None)
    sig.emit(0.04)
    lines = trace.stream.getvalue().splitlines()
    assert len(lines) == 1, lines  # the quick callback is not printed
    assert "influence -> Slow.handler" in lines[0]
    ms = float(lines[0].split("slow ")[1].split(" ms")[0])
    assert 35 <= ms < 1000
    assert "cpu" in lines[0]
    kept = [s for s in trace.recent if s.name == "influence -> Slow.handler"]
    assert len(kept) == 1 and kept[0].seconds >= 0.035 and kept[0].cpu < kept[0].seconds


def test_nested_slices_are_kept_and_found_by_time(trace):
    trace.enable(0.0)  # record all, print none
    inner = traced("inner", lambda: time.sleep(0.02))
    outer = traced("outer", lambda: (inner(), time.sleep(0.01)))
    t0 = time.perf_counter()
    outer()
    t1 = time.perf_counter()
    assert trace.stream.getvalue() == ""
    found = {s.name: s for s in trace.during(t0, t1)}
    assert found.keys() == {"inner", "outer"}
    assert found["inner"].depth == 1 and found["outer"].depth == 0
    assert found["outer"].seconds > found["inner"].seconds >= 0.015
    assert trace.during(t1 + 1.0, t1 + 2.0) == []


def test_off_by_default_and_calls_pass_through():
    off = SlowTrace()
    assert not off.enabled
    assert off.call("x", lambda a, b=0: a + b, 1, b=2) == 3
    assert len(off.recent) == 0


def test_the_environment_variable_switches_it_on():
    code = ("from appedit_viz.model.tracing import TRACE;"
            "print(TRACE.threshold)")
    env = dict(os.environ, APPEDIT_VIZ_TRACE_SLOW="25")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    assert float(out.stdout) == pytest.approx(0.025)
    env["APPEDIT_VIZ_TRACE_SLOW"] = "fast"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "None" and "not a number" in out.stderr


def _busy_python(seconds: float) -> int:
    end, n = time.perf_counter() + seconds, 0
    while time.perf_counter() < end:
        n += 1
    return n


def _asleep(seconds: float) -> None:
    time.sleep(seconds)


def test_the_stack_sampler_names_what_the_thread_ran_with_its_cpu_time():
    """Untraced work is named: a 150 ms Python loop, then a 150 ms sleep, each found with
    most of its time; the loop is charged CPU time (its share of a loaded machine's
    cores), the sleep almost none."""
    from appedit_viz.model.tracing import StackSampler

    sampler = StackSampler(interval=0.002)
    sampler.start()
    try:
        while not sampler.samples:  # a sample before the loop: its CPU is counted from it
            time.sleep(0.001)
        t0 = time.perf_counter()
        _busy_python(0.15)
        t1 = time.perf_counter()
        _asleep(0.15)
        t2 = time.perf_counter()
    finally:
        sampler.stop()
    def here(path: str) -> bool:
        return path.endswith("test_tracing.py")

    busy = sampler.hot_stacks(t0, t1, top=1, depth=1, keep=here)
    sleep = sampler.hot_stacks(t1, t2, top=1, depth=1, keep=here)
    (busy_s, busy_cpu, busy_name), = busy
    (sleep_s, sleep_cpu, sleep_name), = sleep
    assert "_busy_python" in busy_name and busy_s > 0.8 * (t1 - t0)
    assert "_asleep" in sleep_name and sleep_s > 0.8 * (t2 - t1)
    assert busy_cpu > 0.005 and busy_cpu > 5 * sleep_cpu and sleep_cpu < 0.1 * sleep_s
    assert sampler.longest_gap(t1, t2) < 0.1  # nothing held the GIL while it slept
