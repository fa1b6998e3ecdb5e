"""The starts of an interactive solve: the warm start and the coarse-corrected start.

After a stroke the next solve differs from the last one only near the new
dab. ``LabelledSolution`` is what a solve leaves for the next one (columns
named by constraint, rows in the solver's order, with ``A x``), so the
next start and its residual cost column copies and the rows whose paint
changed, not a product with A.

``corrected_start`` then improves that start on the coarse grid: the hybrid
cycle's first CG step weighs its coarse and its (dab-local) Jacobi parts with
one scalar, which uses the coarse part poorly when the residual sits on a new
dab; solving for the coarse correction first does not. From 0 (a cold start)
the coarse problem is the whole solve, so it gets more steps. The step counts
and the weight below are the benchmark's best; its table compares them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from appedit_viz.core.kernels import CompiledOperator, block_product, jacobi_sweep
from appedit_viz.core.solvers.pcg import residual as _residual

if TYPE_CHECKING:
    from appedit_viz.core.solvers.multigrid import Level

COARSE_START_STEPS = 2  # level-1 CG steps from a warm start
COLD_START_STEPS = 5  # and from 0, where the coarse problem is the whole solve
START_OMEGA = 0.8  # Jacobi weight of the fine sweeps after the correction
START_SWEEPS = 1  # fine sweeps after the correction

CoarseCycle = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class LabelledSolution:
    """A finished solve, kept as the next solve's start (rows in the solver's order).

    ``solution`` is read-only: a start that matches it column for column is
    used without a copy, and whoever iterates in a start copies it first.
    """

    labels: tuple[str, ...]
    paint: np.ndarray  # w
    solution: np.ndarray  # x
    product: np.ndarray  # (L + diag(w)) x

    def start_for(self, labels: Sequence[str], w: np.ndarray, b: np.ndarray
                  ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Start, its residual and the rows whose paint changed, for columns named
        ``labels`` under paint ``w`` (``None`` each if no label matches).

        Columns are matched by label (any order, a new label starts at 0).
        ``b - A x0`` with ``A = A_last + diag(w - w_last)`` is
        ``b - (A_last x_last) - (w - w_last) x0``: the kept product and the
        rows whose paint changed, exact without a product with A.
        """
        labels = list(labels)
        if not set(labels) & set(self.labels):
            return None, None, None
        known = [c for c, name in enumerate(labels) if name in self.labels]
        source = [self.labels.index(labels[c]) for c in known]
        if known == source and len(known) == self.solution.shape[1] == len(labels):
            x0 = self.solution  # same columns: no selection, no copy
            residual = b - self.product
        else:
            x0 = np.zeros_like(b)
            x0[:, known] = self.solution[:, source]
            residual = b.copy()  # a new column's start is 0, its residual b
            residual[:, known] -= self.product[:, source]
        changed = np.flatnonzero(w != self.paint)
        residual[changed] -= (w[changed] - self.paint[changed])[:, None] * x0[changed]
        return x0, residual, changed


def corrected_start(fine: sp.csr_matrix | CompiledOperator, levels: list[Level],
                    coarse_cycle: CoarseCycle, b: np.ndarray, x0: np.ndarray | None,
                    residual: np.ndarray | None = None, support: np.ndarray | None = None,
                    steps: int = COARSE_START_STEPS, smoothing: int = START_SWEEPS,
                    omega: float = START_OMEGA) -> np.ndarray:
    """A start corrected on level 1, then smoothed: ``x0 + P y`` with
    ``P^T A P y ~= P^T r0`` (``steps`` CG steps preconditioned by ``coarse_cycle``,
    the cycle below level 0), then ``smoothing`` damped Jacobi sweeps of weight
    ``omega`` on the fine level.

    ``residual``: ``b - A x0`` if the caller has it. ``support``: rows outside
    which it is negligible (the painted rows and those whose paint changed,
    where b vanishes outside the paint): the coarse right-hand side then comes
    from those rows of P instead of a pass over all of P. Returns a new block.
    """
    if residual is None:
        residual = b if x0 is None else _residual(fine, x0, b)[0]
    top = levels[0]
    coarse_rhs = (block_product(top.r, residual) if support is None
                  else np.ascontiguousarray(top.p[support].T @ residual[support]))
    y = _coarse_cg(levels[1].a, coarse_cycle, coarse_rhs, steps)
    x = np.zeros(b.shape) if x0 is None else np.array(x0, dtype=np.float64, order="C")
    block_product(top.p, y, out=x, accumulate=True)
    weight = top.scaled_inv_diag * (omega / top.omega)
    for _ in range(smoothing):
        x = (jacobi_sweep(fine.matrix, x, b, weight) if isinstance(fine, CompiledOperator)
             else x + (b - fine @ x) * weight)
    return x


def _coarse_cg(a: sp.csr_matrix, precondition: CoarseCycle, rhs: np.ndarray, steps: int
               ) -> np.ndarray:
    """``steps`` preconditioned CG iterations from 0 on ``a y = rhs``; a column whose
    residual vanished stays where it is (no division by zero)."""
    y = np.zeros_like(rhs)
    r = rhs.copy()
    z = precondition(r)
    p = z.copy()
    rz = np.einsum("ij,ij->j", r, z)
    for step in range(steps):
        ap = block_product(a, p)
        pap = np.einsum("ij,ij->j", p, ap)
        alpha = np.divide(rz, pap, out=np.zeros_like(rz), where=pap > 0)
        y += p * alpha
        if step == steps - 1:
            break
        r -= ap * alpha
        z = precondition(r)
        rz_new = np.einsum("ij,ij->j", r, z)
        beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0)
        p = z + p * beta
        rz = rz_new
    return y
