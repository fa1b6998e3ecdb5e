"""A job's thread, and the threads it starts, run below the GUI thread's priority."""

from __future__ import annotations

import os
import sys
import threading

import pytest

from appedit_viz.core import threads
from appedit_viz.qt.workers import Worker

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="per-thread niceness is Linux's")


def _niceness() -> int:
    return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())


def _job(_progress, _preview):
    inner: list[int] = []
    helper = threading.Thread(target=lambda: inner.append(_niceness()))
    helper.start()
    helper.join()
    return _niceness(), inner[0]


def test_a_job_and_the_threads_it_starts_run_at_the_workers_niceness(qtbot):
    gui_before = _niceness()
    worker = Worker(_job)
    with qtbot.waitSignal(worker.done, timeout=10000) as done:
        worker.start()
    own, started = done.args[0]
    assert own == started == max(threads.WORKER_NICE, gui_before)
    assert _niceness() == gui_before  # the GUI thread keeps its own


def test_niceness_zero_leaves_a_job_at_the_gui_threads_priority(qtbot, monkeypatch):
    monkeypatch.setattr(threads, "WORKER_NICE", 0)
    worker = Worker(_job)
    with qtbot.waitSignal(worker.done, timeout=10000) as done:
        worker.start()
    assert done.args[0] == (_niceness(), _niceness())
