"""Thread limits and priorities shared by the numeric stages and the job threads."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

_BLAS = None
_HELPERS: dict[tuple[str, int], ThreadPoolExecutor] = {}  # (name, niceness) -> its pool


def usable_cores() -> int:
    """CPUs this process may run on (its affinity where the OS tells it, as scipy's
    ``workers=-1`` counts them)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def one_blas_thread():
    """A context in which BLAS runs on one thread (process-wide, while it lasts).

    On a small, busy machine a second BLAS thread that is not scheduled turns
    tiny dense work into stalls, and BLAS threads spinning for work take the
    cores of our own workers. With one thread, results also no longer depend
    on the machine's core count.
    """
    global _BLAS
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # optional: without it, only speed is lost
        return contextlib.nullcontext()
    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


WORKER_NICE = 10  # niceness of background job threads (0: as the GUI thread)


def lower_thread_priority(nice: int | None = None) -> bool:
    """Give the calling thread, and every thread it starts from now on (Linux threads
    inherit their creator's niceness), niceness ``nice`` (default ``WORKER_NICE``).

    A background job's threads then yield a core to the GUI thread (and the renderer's
    threads it drives) whenever that one has work, instead of sharing the cores with it
    evenly; with nothing else to run they run as fast as before. On Linux niceness is
    per thread (``setpriority`` on the thread's id); elsewhere, or without permission,
    nothing changes and False is returned. An unprivileged thread can never take its
    priority back, so only threads that stay background threads call this (a job's
    own, and the pools it starts); a thread already at least as nice is left alone.
    """
    nice = WORKER_NICE if nice is None else nice
    if nice <= 0 or not sys.platform.startswith("linux"):
        return False
    if thread_niceness() >= nice:
        return True
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
    except OSError:
        return False
    return True


def helper_thread(name: str) -> ThreadPoolExecutor:
    """A pool of one thread named ``name`` for the calling thread's priority, started
    once per niceness (its thread is started by the first caller and so inherits that
    caller's niceness): a job's second halves never take a core from the GUI thread,
    and the GUI thread's never wait behind a lowered job's helper."""
    key = (name, thread_niceness())
    pool = _HELPERS.get(key)
    if pool is None:
        pool = _HELPERS.setdefault(key, ThreadPoolExecutor(1, thread_name_prefix=name))
    return pool


def thread_niceness() -> int:
    """The calling thread's niceness on Linux (per thread there), else 0."""
    if not hasattr(os, "getpriority"):
        return 0
    try:
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    except OSError:
        return 0
