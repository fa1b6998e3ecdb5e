"""The linear system of Eq. 4 for the influence functions of Sec. 5.2.

``A = diag(w + sum_j z_ij) - Z`` with ``w_i = 1`` on painted samples. A graph
component with no paint makes A singular there; such components are removed
from the system and keep their parameters (their influence is 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from appedit_viz.core.graph import AppearanceGraph


class KeptSystem:
    """What a system restricted to its ``kept`` rows shares: the restricted matrix
    and the moves between kept rows and all ``n_samples``. Needs the attributes
    ``laplacian``, ``kept``, ``n_samples`` and ``constraint_samples``."""

    laplacian: sp.csr_matrix
    kept: np.ndarray
    n_samples: int
    constraint_samples: tuple[np.ndarray, ...]

    @property
    def n_constraints(self) -> int:
        return len(self.constraint_samples)

    def kept_matrix(self, diagonal: np.ndarray) -> sp.csr_matrix:
        """L restricted to the kept rows and columns, plus ``diag(diagonal[kept])``."""
        kept, lap = self.kept, self.laplacian
        # Components are closed under Z, so restricting rows and columns loses no edge.
        lap_kept = lap[kept][:, kept] if len(kept) < self.n_samples else lap
        return (lap_kept + sp.diags(diagonal[kept])).tocsr()

    def scatter(self, solution: np.ndarray, dtype=np.float64) -> np.ndarray:
        """(M, C) solution -> (C, N) values over all samples, 0 outside."""
        out = np.zeros((solution.shape[1], self.n_samples), dtype=dtype)
        out[:, self.kept] = solution.T
        return out

    def gather(self, influence: np.ndarray) -> np.ndarray:
        """(C, N) influence -> (M, C) start vector for a warm-started solve."""
        return np.ascontiguousarray(np.asarray(influence, dtype=np.float64)[:, self.kept].T)


@dataclass
class InfluenceSystem(KeptSystem):
    """A u_c = w_c for every constraint c, restricted to the painted components.

    ``matrix`` and ``rhs`` are assembled on first use only: the cached
    multigrid path solves on the full Laplacian in its own order and needs
    neither, so a stroke does not pay for an (N, C) block and a position map.
    """

    laplacian: sp.csr_matrix  # (N, N) L of the whole graph
    painted: np.ndarray  # (N,) bool, w_i = 1
    constraint_samples: tuple[np.ndarray, ...]  # int64 sample indices of each constraint
    kept: np.ndarray  # sample indices in the system, ascending
    n_samples: int
    unconstrained_components: np.ndarray  # labels of components without paint
    unconstrained_samples: int

    @cached_property
    def rhs(self) -> np.ndarray:
        """(M, C) indicator of each constraint's samples, rows in ``kept`` order."""
        position = np.full(self.n_samples, -1, dtype=np.int64)
        position[self.kept] = np.arange(len(self.kept))
        rhs = np.zeros((len(self.kept), len(self.constraint_samples)))
        for c, s in enumerate(self.constraint_samples):
            rhs[position[s], c] = 1.0
        return rhs

    @cached_property
    def matrix(self) -> sp.csr_matrix:
        """A on the kept samples, (M, M), SPD."""
        return self.kept_matrix(self.painted.astype(np.float64))


def check_disjoint_painted(constraint_samples: Sequence[np.ndarray], n_samples: int) -> None:
    """``check_disjoint`` (the same errors) without its per-sample array: the work grows
    with the painted samples, not with the dataset (millions of texels)."""
    samples = [np.asarray(s, dtype=np.int64) for s in constraint_samples]
    for c, s in enumerate(samples):
        if s.size and (s.min() < 0 or s.max() >= n_samples):
            raise ValueError(f"constraint {c} has sample indices outside [0, {n_samples - 1}]")
    every = np.concatenate(samples) if samples else np.empty(0, dtype=np.int64)
    owner = np.repeat(np.arange(len(samples)), [len(s) for s in samples])
    order = np.argsort(every, kind="stable")  # a sample's constraints in order
    every, owner = every[order], owner[order]
    clash = np.flatnonzero((every[1:] == every[:-1]) & (owner[1:] != owner[:-1]))
    if clash.size:
        k = int(clash[0])
        raise ValueError(f"sample {int(every[k])} is in constraints {int(owner[k])} and "
                         f"{int(owner[k + 1])}")


def check_disjoint(constraint_samples: Sequence[np.ndarray], n_samples: int) -> np.ndarray:
    """Each sample index in range and in at most one constraint; returns each
    sample's constraint (-1: none)."""
    seen = np.full(n_samples, -1, dtype=np.int64)
    for c, s in enumerate(constraint_samples):
        s = np.asarray(s, dtype=np.int64)
        if s.size and (s.min() < 0 or s.max() >= n_samples):
            raise ValueError(f"constraint {c} has sample indices outside [0, {n_samples - 1}]")
        clash = seen[s] >= 0
        if clash.any():
            i = int(s[np.argmax(clash)])
            raise ValueError(f"sample {i} is in constraints {seen[i]} and {c}")
        seen[s] = c
    return seen


def unconstrained_components(graph: AppearanceGraph, painted: np.ndarray) -> np.ndarray:
    """Labels of the graph components that contain no painted sample (ascending).

    The system is undefined there (the paper's Sec. 5.2), so they are left out.
    """
    touched = np.unique(graph.components[np.asarray(painted, dtype=bool)])
    return np.setdiff1d(np.arange(graph.n_components), touched)


def build_system(
    graph: AppearanceGraph,
    constraint_samples: Sequence[np.ndarray],
    laplacian: sp.csr_matrix | None = None,
) -> InfluenceSystem:
    """The system for these constraints (A and the right-hand sides are assembled when
    first used); ``laplacian`` may be passed in cached."""
    n = graph.n_samples
    if not constraint_samples:
        raise ValueError("at least one constraint is needed")
    samples = tuple(np.asarray(s, dtype=np.int64) for s in constraint_samples)
    painted = check_disjoint(samples, n) >= 0
    unconstrained = unconstrained_components(graph, painted)
    kept = (np.flatnonzero(~np.isin(graph.components, unconstrained)) if len(unconstrained)
            else np.arange(n))
    return InfluenceSystem(
        laplacian=graph.laplacian() if laplacian is None else laplacian, painted=painted,
        constraint_samples=samples, kept=kept, n_samples=n,
        unconstrained_components=unconstrained,
        unconstrained_samples=int(n - len(kept)),
    )
