"""Solvers of the influence system ``(L + diag(w)) U = W``, one column per constraint.

- ``pcg``: block preconditioned CG on a given matrix (``jacobi``, ``pyamg``) and
  ``direct`` (sparse LU), with the residual helpers.
- ``multigrid``: ``LaplacianMultigrid``, smoothed aggregation of L built once per
  graph and reused across strokes, with its cycles.
- ``interactive``: the starts of a solve after a stroke (warm, coarse-corrected).

The solver names a user chooses (``SOLVERS``) are ``multigrid`` (the default,
``LaplacianMultigrid``), ``pyamg``, ``jacobi`` (the paper's), ``direct`` and
``auto`` (``adaptive``: Jacobi-CG first where that is cheaper than building the
multigrid, the default of a one-shot ``propagate``).
"""

from __future__ import annotations

from appedit_viz.core.choices import AUTO_SOLVER, DEFAULT_SOLVER, ONE_SHOT_SOLVER, SOLVERS
from appedit_viz.core.solvers.interactive import LabelledSolution
from appedit_viz.core.solvers.multigrid import LaplacianMultigrid
from appedit_viz.core.solvers.pcg import (
    DEFAULT_TOL,
    PreviewCallback,
    SolveResult,
    relative_residuals,
    rows,
    solve,
)

# Names earlier versions wrote: "amg" was the cached multigrid in sessions and the
# CLI, "cg" the CLI's Jacobi-preconditioned CG.
LEGACY_SOLVERS = {"amg": "multigrid", "cg": "jacobi"}


def solver_name(name: str) -> str:
    """The current name of a solver (older names mapped); ValueError if unknown."""
    current = LEGACY_SOLVERS.get(name, name)
    if current not in SOLVERS:
        raise ValueError(f"unknown solver '{name}' (choose {', '.join(SOLVERS)})")
    return current


__all__ = [
    "AUTO_SOLVER", "DEFAULT_SOLVER", "DEFAULT_TOL", "LEGACY_SOLVERS", "ONE_SHOT_SOLVER",
    "SOLVERS", "LabelledSolution",
    "LaplacianMultigrid", "PreviewCallback", "SolveResult", "relative_residuals", "rows",
    "solve", "solver_name",
]
