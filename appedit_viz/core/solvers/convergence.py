"""How far a CG solve is, for a progress bar: the iteration and the residual.

The fraction is ``log(residual) / log(tol)``, the share of the orders of
magnitude from 1 (the relative residual of a zero start) down to the tolerance.
"""

from __future__ import annotations

import math
import time

from appedit_viz.core.progress import Progress

PROGRESS_SECONDS = 0.1  # at most ten iteration reports a second: each is a signal to the GUI


def convergence_fraction(residual: float, tol: float) -> float:
    """``log(residual) / log(tol)`` in [0, 1]; 1 at or below the tolerance."""
    if residual <= tol:
        return 1.0
    if not residual < 1.0:  # also NaN
        return 0.0
    return math.log(residual) / math.log(tol)


class ConvergenceReport:
    """Reports a CG solve's iteration and worst relative residual against ``tol``
    (stage "solve"), at most every ``PROGRESS_SECONDS`` except the last one.

    The fraction never decreases (a CG residual is not monotone in the 2-norm)."""

    def __init__(self, prog: Progress, tol: float):
        self._prog = prog
        self._tol = tol
        self._interval = PROGRESS_SECONDS
        self._next = 0.0
        self.fraction = 0.0

    def __call__(self, iteration: int, residual: float, final: bool = False) -> None:
        now = time.perf_counter()
        if not final and now < self._next:
            return
        self._next = now + self._interval
        self.fraction = max(self.fraction, convergence_fraction(residual, self._tol))
        self._prog.report("solve", self.fraction,
                          f"iteration {iteration}, residual {residual:.1e} "
                          f"(tolerance {self._tol:.0e})")
