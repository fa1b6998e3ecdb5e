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
and the weight below are the benchmark's best; its table compares them. From a
warm start the coarse steps are preconditioned additively on level 1 (Jacobi
plus the coarser correction, as the hybrid cycle does on level 0): a V-cycle
there costs two level-1 products per step, whose dense Galerkin rows make
them most of the start's cost, for the same start (benchmarks/first_preview.py).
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

COARSE_START_STEPS = 3  # level-1 CG steps from a warm start
COARSE_START_CYCLE = "hybrid"  # their preconditioner (see LaplacianMultigrid.start_cycle)
COLD_START_STEPS = 5  # and from 0, where the coarse problem is the whole solve
START_OMEGA = 0.8  # Jacobi weight of the fine sweeps after the correction
START_SWEEPS = 1  # fine sweeps after the correction

CoarseCycle = Callable[[np.ndarray], np.ndarray]
CorrectedHook = Callable[[np.ndarray], None]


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
        x0, changed = self.start(labels, w)
        if x0 is None:
            return None, None, None
        columns = self._columns(labels)
        if columns is None:  # same columns: no selection
            residual = b - self.product
        else:
            residual = b - _placed(self.product, *columns, b.shape)  # a new column's is b
        residual[changed] -= (w[changed] - self.paint[changed])[:, None] * x0[changed]
        return x0, residual, changed

    def start(self, labels: Sequence[str], w: np.ndarray
              ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``start_for``'s start and changed rows, without the residual (``None`` each
        if no label matches). The start is the kept block itself when the columns are
        the same (read-only), else a new block."""
        if not set(labels) & set(self.labels):
            return None, None
        changed = np.flatnonzero(w != self.paint)
        columns = self._columns(labels)
        if columns is None:
            return self.solution, changed
        return _placed(self.solution, *columns, (len(w), len(labels))), changed

    def residual_rows(self, labels: Sequence[str], w: np.ndarray, b: np.ndarray,
                      x0: np.ndarray, at: np.ndarray) -> np.ndarray:
        """Rows ``at`` of ``start_for``'s residual for the start ``x0`` (the work grows
        with ``len(at)``, not with the block)."""
        columns = self._columns(labels)
        residual = np.array(b[at], dtype=np.float64)
        if columns is None:
            residual -= self.product[at]
        else:
            known, source = columns
            residual[:, known] -= self.product[at][:, source]
        residual -= (w[at] - self.paint[at])[:, None] * x0[at]
        return residual

    def _columns(self, labels: Sequence[str]) -> tuple[list[int], list[int]] | None:
        """(columns of ``labels`` that are kept, their columns here); ``None``: the same
        columns in the same order."""
        labels = list(labels)
        known = [c for c, name in enumerate(labels) if name in self.labels]
        source = [self.labels.index(labels[c]) for c in known]
        if known == source and len(known) == self.solution.shape[1] == len(labels):
            return None
        return known, source


def _placed(block: np.ndarray, known: list[int], source: list[int], shape: tuple[int, int]
            ) -> np.ndarray:
    """A zero block of ``shape`` with ``block``'s columns ``source`` at ``known``; columns
    that stay in one run (a constraint added after the others) are copied as one slice,
    without the temporary a fancy index makes."""
    if not known:
        return np.zeros(shape)
    out = np.empty(shape)
    out[:, [c for c in range(shape[1]) if c not in known]] = 0.0  # the new columns
    k = len(known)
    if known == list(range(known[0], known[0] + k)) and \
            source == list(range(source[0], source[0] + k)):
        out[:, known[0]:known[0] + k] = block[:, source[0]:source[0] + k]
    else:
        out[:, known] = block[:, source]
    return out


def corrected_start(fine: sp.csr_matrix | CompiledOperator, levels: list[Level],
                    coarse_cycle: CoarseCycle, b: np.ndarray, x0: np.ndarray | None,
                    residual: np.ndarray | None = None, support: np.ndarray | None = None,
                    steps: int = COARSE_START_STEPS, smoothing: int = START_SWEEPS,
                    omega: float = START_OMEGA, *, on_corrected: CorrectedHook | None = None,
                    overwrite_x0: bool = False) -> np.ndarray:
    """A start corrected on level 1, then smoothed: ``x0 + P y`` with
    ``P^T A P y ~= P^T r0`` (``steps`` CG steps preconditioned by ``coarse_cycle``,
    the cycle below level 0), then ``smoothing`` damped Jacobi sweeps of weight
    ``omega`` on the fine level.

    ``residual``: ``b - A x0`` if the caller has it, or only its ``support`` rows.
    ``support``: rows outside which it is negligible (from a warm start the rows
    whose paint changed and a new column's paint; from 0 the painted rows, as b
    vanishes outside the paint): the coarse right-hand side then comes from
    those rows of P instead of a pass over all of P. ``on_corrected(x)`` sees
    the result before it is returned (a preview that need not wait for the
    caller's residual; it must not keep ``x``). ``overwrite_x0``: accumulate in
    ``x0`` itself (a C-ordered float64 block the caller gives up). Returns the
    corrected block.
    """
    top = levels[0]
    if residual is None:
        residual = b if x0 is None else _residual(fine, x0, b)[0]
    if support is None:
        coarse_rhs = block_product(top.r, residual)
    else:
        at_support = residual if len(residual) == len(support) else residual[support]
        coarse_rhs = np.ascontiguousarray(top.p[support].T @ at_support)
    y = _coarse_cg(levels[1].a, coarse_cycle, coarse_rhs, steps)
    if x0 is None:
        x = np.zeros(b.shape)
    elif overwrite_x0 and x0.dtype == np.float64 and x0.flags.c_contiguous \
            and x0.flags.writeable:
        x = x0
    else:
        x = np.array(x0, dtype=np.float64, order="C")
    block_product(top.p, y, out=x, accumulate=True)
    weight = top.scaled_inv_diag * (omega / top.omega)
    for _ in range(smoothing):
        x = (jacobi_sweep(fine.matrix, x, b, weight) if isinstance(fine, CompiledOperator)
             else x + (b - fine @ x) * weight)
    if on_corrected is not None:
        on_corrected(x)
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
