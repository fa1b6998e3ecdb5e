"""The paper's algorithm done plainly: the yardstick of the benchmark.

Nothing here is tuned: the whole raw feature matrix in memory and a PCA of
its covariance, exact kd-tree neighbours, the symmetric kNN graph with
gaussian weights divided by the largest degree (Sec. 5.1), and conjugate
gradients with a Jacobi preconditioner, one right-hand side at a time, in
float64 (Sec. 5.2). The benchmark divides every optimised figure by this
one, measured in the same process on the same data.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.editfile import load_edit_file
from appedit_viz.core.edits import EditPlan
from appedit_viz.core.features import estimate_diameter, raw_features, sample_direction_pairs

BASELINE_TOL = 1e-6


def features(model: BRDFModel, params: np.ndarray, n_directions: int = 100,
             n_components: int = 15, seed: int = 20070805) -> np.ndarray:
    """Eq. 1-2: raw features, PCA to ``n_components``, largest distance about 1."""
    wi, wo = sample_direction_pairs(n_directions, seed)
    raw = raw_features(model, np.asarray(params, dtype=np.float64), wi, wo)
    centred = raw - raw.mean(axis=0)
    evals, evecs = np.linalg.eigh(centred.T @ centred)
    reduced = centred @ evecs[:, ::-1][:, :n_components]
    return reduced / (estimate_diameter(reduced) or 1.0)


def neighbors(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact k nearest other samples by a kd-tree: (indices, distances)."""
    dist, idx = cKDTree(points).query(points, k=k + 1)
    return idx[:, 1:], dist[:, 1:]


def weights(idx: np.ndarray, dist: np.ndarray, sigma: float = 1.0) -> sp.csr_matrix:
    """Z: union of the kNN lists, ``exp(-d^2 / 2 sigma^2) / max degree``."""
    n, k = idx.shape
    rows = np.repeat(np.arange(n), k)
    t = np.exp(-dist.ravel() ** 2 / (2.0 * sigma**2))
    directed = sp.csr_matrix((t, (rows, idx.ravel())), shape=(n, n))
    z = directed.maximum(directed.T).tocsr()
    return z / np.diff(z.indptr).max()


def solve(z: sp.csr_matrix, constraint_samples: Sequence[np.ndarray],
          tol: float = BASELINE_TOL, maxiter: int = 20_000) -> tuple[np.ndarray, list[int]]:
    """Eq. 4 for each constraint alone: (C, N) influences and CG iterations.

    Every component is kept (a component without paint then has influence 0
    as its exact solution, so CG leaves it there from a zero start).
    """
    n = z.shape[0]
    painted = np.zeros(n)
    for s in constraint_samples:
        painted[s] = 1.0
    a = (sp.diags(np.asarray(z.sum(axis=1)).ravel() + painted) - z).tocsr()
    jacobi = sp.diags(1.0 / np.maximum(a.diagonal(), 1e-300))
    out, iterations = np.zeros((len(constraint_samples), n)), []
    for c, s in enumerate(constraint_samples):
        b = np.zeros(n)
        b[s] = 1.0
        count = [0]
        u, _ = spla.cg(a, b, rtol=tol, atol=0.0, maxiter=maxiter, M=jacobi,
                       callback=lambda _x, count=count: count.__setitem__(0, count[0] + 1))
        out[c] = u
        iterations.append(count[0])
    return out, iterations


def laplacian(z: sp.csr_matrix) -> sp.csr_matrix:
    """``D - Z``, the graph Laplacian of the weights."""
    return (sp.diags(np.asarray(z.sum(axis=1)).ravel()) - z).tocsr()


def propagate(material: str, edits: str, out: str, timings: dict | None = None) -> int:
    """The baseline's ``propagate``: file in, edited file out, nothing cached.

    ``timings``, if given, receives each stage's wall seconds (the work is the same).
    """
    from appedit_viz.materials import load_material, save_material

    stage = _StageClock(timings)
    dataset, model = load_material(material)
    constraints = load_edit_file(edits, model, dataset.n_samples).constraints
    stage("read")
    feats = features(model, dataset.params)
    stage("features")
    z = weights(*neighbors(feats, 10))
    stage("graph")
    influence, _ = solve(z, [c.samples for c in constraints])
    stage("solve")
    edited = EditPlan(model, constraints).apply(dataset.params, np.clip(influence, 0, 1))
    stage("edit")
    save_material(out, dataset.with_params(edited))
    stage("write")
    return 0


class _StageClock:
    """``clock(name)`` stores the wall seconds since the previous call under ``name``."""

    def __init__(self, timings: dict | None):
        self.timings = timings
        self.last = time.perf_counter()

    def __call__(self, name: str) -> None:
        now = time.perf_counter()
        if self.timings is not None:
            self.timings[name] = now - self.last
        self.last = now
