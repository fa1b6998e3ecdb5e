"""Run several methods on the same strokes: influences, time, peak memory, scores.

Peak memory is tracemalloc's: every numpy array and Python object allocated
while the method runs (numpy reports its buffers to tracemalloc), above what
was allocated when it started. Memory that a C library allocates on its own
(SuperLU's factors, BLAS work space) is not seen, so it is a lower bound for
``image-space``. Features are computed once, before any method is timed, and
shared (they are the same input to every method). A method's ``prepare``
(work on the data alone: AppWand's graph and multigrid) is timed apart
from its per-stroke ``seconds`` and outside the memory trace.
"""

from __future__ import annotations

import gc
import time
import tracemalloc
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from appedit_viz.core.edits import Constraint
from appedit_viz.core.methods.base import MethodInfluence, PropagationMethod
from appedit_viz.core.methods.scoring import score
from appedit_viz.core.progress import Progress, as_progress


@dataclass
class MethodRun:
    influence: MethodInfluence
    peak_bytes: int
    scores: dict | None
    prepare_seconds: float = 0.0

    def summary(self) -> dict:
        inf = self.influence
        sums = inf.values.sum(axis=0)
        reached = inf.values.max(axis=0) > 0
        return {
            "method": inf.method,
            "settings": inf.settings,
            "prepare_seconds": round(self.prepare_seconds, 6),
            "seconds": round(inf.seconds, 6),
            "peak_memory_mb": round(self.peak_bytes / 2**20, 3),
            "reached_samples": int(reached.sum()),
            "max_sum_deviation": float(np.abs(sums[reached] - 1.0).max()) if reached.any()
            else None,
            "details": inf.details,
            "scores": self.scores,
        }


def run_method(method: PropagationMethod, propagator, constraints: Sequence[Constraint],
               labels: np.ndarray | None = None, blend: np.ndarray | None = None,
               max_blend: float = 0.02, progress: Progress | None = None) -> MethodRun:
    """One method, timed and memory-traced; scored when ``labels`` are given."""
    prog = as_progress(progress)
    propagator.features(prog)  # shared input, outside the measurement
    t0 = time.perf_counter()
    method.prepare(propagator, prog)  # per dataset (AppWand's graph), timed on its own
    prepare_seconds = time.perf_counter() - t0
    gc.collect()
    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    try:
        inf = method.influence(propagator, constraints, prog)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        if started:
            tracemalloc.stop()
    scores = None
    if labels is not None:
        scores = score(inf.assignment(), labels, constraints, blend, max_blend)
    return MethodRun(inf, max(0, peak - base), scores, prepare_seconds)


def run_methods(methods: Sequence[PropagationMethod], propagator,
                constraints: Sequence[Constraint], labels=None, blend=None,
                max_blend: float = 0.02, progress: Progress | None = None) -> list[MethodRun]:
    """Every method on the same propagator (features computed once) and strokes."""
    return [run_method(m, propagator, constraints, labels, blend, max_blend, progress)
            for m in methods]
