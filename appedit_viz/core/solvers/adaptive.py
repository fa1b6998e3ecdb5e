"""The one-shot solver (``auto``): Jacobi-CG while it is cheaper than building the multigrid.

A batch ``propagate`` solves once, so the multigrid's set-up (ordering,
aggregation, coarse Laplacians, its kernels and pyamg) is a cost it pays only
to save iterations. Jacobi-CG needs no set-up, and on a small graph (a
texture set reduced to its appearances) it converges in fewer iterations than
the set-up is worth; on a large one it needs hundreds (Table 1), more than
the multigrid's whole solve.

So ``auto`` runs the multigrid directly on graphs above ``JACOBI_MAX_NODES``
and otherwise starts Jacobi-CG on all right-hand sides at once, with a
budget: the multigrid's cost in Jacobi iterations (``multigrid_budget``, from
the measured time of one iteration). If Jacobi has not converged when the
budget is spent, the multigrid is built and continues from Jacobi's iterate.
Either way the result meets the same relative residual, and a wrong guess
costs at most the budget, about the multigrid's own cost (so at most twice
the better choice). CG's early residual rates neither bound nor estimate the
iterations left (too high on one demo, too low on another: docs/algorithm.md),
so the rule does not extrapolate them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

JACOBI_MAX_NODES = 50_000  # larger graphs go to the multigrid directly (Table 1: >= 200 its)
# The multigrid's set-up and solve, in Jacobi iterations of the same graph (a fused product
# each): set-up about 50-70, a solve of 30-55 iterations at about 1.5 products each.
MULTIGRID_PRODUCTS = 130
# What the multigrid loads besides (pyamg, its compiled kernels): about 0.3 s per process.
MULTIGRID_FIXED_SECONDS = 0.3
PROBE_ITERATIONS = 10  # iterations timed before the budget is set


@dataclass
class SolverChoice:
    """What ``auto`` did: the solver that finished and how far Jacobi got first."""

    solver: str  # "jacobi" or "multigrid"
    jacobi_iterations: int = 0
    reason: str = ""


def multigrid_budget(seconds_per_iteration: float, fixed_seconds: float) -> float:
    """Jacobi iterations that cost as much as building and running the multigrid."""
    return MULTIGRID_PRODUCTS + fixed_seconds / max(seconds_per_iteration, 1e-9)


class JacobiBudget:
    """``block_pcg``'s stop rule: True once Jacobi should hand over to the multigrid.

    The first ``PROBE_ITERATIONS`` are timed (from the second: the first may load
    a kernel) to set the budget; then it stops when the budget is spent.
    """

    def __init__(self, fixed_seconds: float = MULTIGRID_FIXED_SECONDS):
        self.fixed_seconds = fixed_seconds
        self.budget = math.inf
        self.reason = ""
        self._t1: float | None = None

    def __call__(self, it: int, residuals: np.ndarray) -> bool:
        if it == 1:
            self._t1 = time.perf_counter()
        elif it == PROBE_ITERATIONS + 1 and self._t1 is not None:
            per = (time.perf_counter() - self._t1) / PROBE_ITERATIONS
            self.budget = multigrid_budget(per, self.fixed_seconds)
        if it > PROBE_ITERATIONS and it >= self.budget:
            self.reason = f"not converged within the budget of {self.budget:.0f} iterations"
            return True
        return False
