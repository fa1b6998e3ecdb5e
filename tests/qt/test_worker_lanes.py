"""Detached workers of one lane run one at a time, in the order started."""

from __future__ import annotations

import threading
import time

from appedit_viz.qt.workers import Worker, start_detached


def _timed(spans: list, name: str, seconds: float, started: threading.Event | None = None):
    def job(_progress, _preview):
        t0 = time.perf_counter()
        if started is not None:
            started.set()
        time.sleep(seconds)
        spans.append((name, t0, time.perf_counter()))
        return name
    return job


def test_workers_of_one_lane_run_in_turn_and_in_order(qtbot):
    spans: list = []
    done: list = []
    workers = [Worker(_timed(spans, name, 0.05)) for name in "abc"]
    for w in workers:
        w.done.connect(done.append)
        start_detached(w, lane="test-lane")
    assert workers[0].isRunning() and not workers[1].isRunning()
    qtbot.waitUntil(lambda: len(done) == 3, timeout=10000)
    assert done == ["a", "b", "c"]
    ordered = sorted(spans, key=lambda s: s[1])
    assert [s[0] for s in ordered] == ["a", "b", "c"]
    for (_, _, end), (_, start, _) in zip(ordered, ordered[1:], strict=False):
        assert start >= end  # never two of the lane at once


def test_a_worker_without_a_lane_runs_beside_a_lane(qtbot):
    spans: list = []
    done: list = []
    started = threading.Event()
    slow = Worker(_timed(spans, "slow", 0.5, started))
    free = Worker(_timed(spans, "free", 0.01))
    for w in (slow, free):
        w.done.connect(done.append)
    start_detached(slow, lane="test-lane-2")
    assert started.wait(5)
    start_detached(free)
    qtbot.waitUntil(lambda: len(done) == 2, timeout=10000)
    assert done == ["free", "slow"]  # it did not wait for the lane's worker
