"""Thread limits shared by the numeric stages."""

from __future__ import annotations

import contextlib

_BLAS = None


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
