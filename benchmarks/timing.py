"""Repeated measurements, and the accuracy every timed result is scored by."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from benchmarks.memory import PeakRSS

TIGHT_TOL = 1e-10  # the "converged" reference every error is measured against
INTERACTIVE_TOL = 1e-5  # the re-solve after a stroke
PREVIEW_ERROR, VISUAL_ERROR = 0.05, 0.01
STROKES_PER_REPEAT = 5  # the interactive loop is short: more samples of it per repeat
RECALL_ROWS = 20_000  # recall is estimated on this many random rows


class Samples:
    """Repeated measurements of named figures; the table shows their medians."""

    def __init__(self):
        self.values: dict[str, list[float]] = {}

    def add(self, key: str, value: float) -> None:
        self.values.setdefault(key, []).append(float(value))

    def timed(self, key: str, fn: Callable, *args, **kwargs):
        with PeakRSS() as mem:
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            self.add(key, time.perf_counter() - t0)
        self.add(key + ".mem_mb", mem.mb)
        return out

    def medians(self) -> dict[str, float]:
        return {k: float(np.median(v)) for k, v in self.values.items()}


def max_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max())


class Timeline:
    """Preview callback: when each CG iterate arrived; scored after the solve.

    Only a copy is taken during the solve, so the measurement adds one
    memcpy per iteration, not the scoring.
    """

    def __init__(self, reference_kept: np.ndarray):
        self.reference = reference_kept  # (M, C)
        self.t0 = time.perf_counter()
        self.iterates: list[tuple[float, np.ndarray]] = []

    def __call__(self, it: int, x: np.ndarray, res: np.ndarray) -> None:
        self.iterates.append((time.perf_counter() - self.t0, x.copy()))

    @property
    def points(self) -> list[tuple[float, float]]:
        return [(t, max_error(np.clip(x, 0.0, 1.0), self.reference)) for t, x in self.iterates]

    def time_to(self, error: float) -> float:
        return next((t for t, e in self.points if e <= error), float("inf"))


def matvec_seconds(matrix, runs: int = 9) -> float:
    """Median time of one scipy ``A @ x``: the gauge of how fast the machine is during the run."""
    x = np.random.default_rng(0).random(matrix.shape[1])
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        matrix @ x
        times.append(time.perf_counter() - t0)
    return float(np.median(times))
