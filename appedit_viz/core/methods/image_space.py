"""``image-space``: Lischinski et al. 2006's propagation, on the sample layout.

Their interactive tone adjustment minimises
``sum_i w_i (f_i - g_i)^2 + lambda sum_(i,j) h_ij (f_i - f_j)^2`` over
*spatial* neighbours, with ``h_ij = 1 / (|l_i - l_j|^alpha + eps)`` and
``l`` the log luminance: the edit spreads within spatially contiguous
regions and stops at luminance edges. One sparse SPD system per constraint
(W + lambda L_h) u_c = w_c, solved here with a sparse LU factorisation
(SciPy's SuperLU; the affinities span eps^-1, too stiff for plain CG).

Neighbours: 4-neighbours on a texture grid (plus the same texel in the
next frame of a sequence), the triangle edges of a mesh, else the ``knn``
nearest positions. Luminance: the mean of the appearance matrix's
reflected radiance (``appearance.py``), Rec. 709 weights.

``threshold`` > 0 is the Lumabrush: every unpainted sample whose log
luminance lies within ``threshold`` of a constraint's mean over its strokes
joins that constraint (the nearest mean if several), as Lischinski's brush
adds constraints within a global threshold.

As with AppWand, (W + lambda L) sum_c u_c = W 1 makes the influences add up
to one in every connected piece of the layout with paint; pieces without
paint get 0.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.methods.appearance import appearance_matrix, luminance
from appedit_viz.core.methods.base import Option, PropagationMethod

LOG_FLOOR = 1e-4  # luminance floor before the log (black stays finite)


class ImageSpaceMethod(PropagationMethod):
    name = "image-space"
    summary = ("Lischinski et al. 2006: spatial neighbours, log-luminance edge-stopping "
               "affinities, sparse SPD solve; threshold > 0 adds Lumabrush constraints")
    options = (
        Option("lam", float, 0.2, "smoothness weight lambda", 1e-9, 1e9),
        Option("alpha", float, 1.0, "sensitivity to luminance differences", 0.0, 10.0),
        Option("eps", float, 1e-7, "affinity regulariser epsilon", 1e-12, 1.0),
        Option("threshold", float, 0.0,
               "Lumabrush: add samples within this log-luminance distance (0: off)", 0.0, 100.0),
        Option("knn", int, 6, "position neighbours for point data (no grid, no mesh)", 1, 100),
        Option("directions", int, 16, "direction pairs for the luminance", 1, 1000),
    )
    sums_to_one = True

    def _values(self, propagator, constraints, progress):
        s = self.settings
        data = propagator.dataset
        lum = luminance(appearance_matrix(propagator.model, data.params, s["directions"],
                                          propagator.settings.feature_seed))
        log_l = np.log(np.maximum(lum, LOG_FLOOR))
        samples = [con.samples for con in constraints]
        added = 0
        if s["threshold"] > 0:
            samples, added = lumabrush(log_l, samples, s["threshold"])
        progress.check()
        i, j = layout_edges(data, s["knn"])
        h = 1.0 / (np.abs(log_l[i] - log_l[j]) ** s["alpha"] + s["eps"])
        n = data.n_samples
        z = sp.coo_matrix((np.concatenate([h, h]), (np.concatenate([i, j]),
                                                    np.concatenate([j, i]))), shape=(n, n)).tocsr()
        values = solve_screened(z, samples, s["lam"])
        details = {"edges": int(len(i)), "lumabrush_added": int(added),
                   "constraint_samples": [int(len(x)) for x in samples]}
        return values, details, None


def lumabrush(log_l: np.ndarray, samples: list[np.ndarray], threshold: float):
    """Constraints grown by every sample within ``threshold`` of a stroke mean."""
    means = np.array([log_l[s].mean() for s in samples])
    gap = np.abs(log_l[:, None] - means[None, :])  # (N, C)
    nearest = np.argmin(gap, axis=1)
    within = gap[np.arange(len(log_l)), nearest] <= threshold
    painted = np.zeros(len(log_l), dtype=bool)
    for s in samples:
        painted[s] = True
    grown = []
    for c, s in enumerate(samples):
        extra = np.flatnonzero(within & ~painted & (nearest == c))
        grown.append(np.union1d(s, extra))
    return grown, int(sum(len(g) for g in grown) - sum(len(s) for s in samples))


def layout_edges(data: MaterialDataset, knn: int) -> tuple[np.ndarray, np.ndarray]:
    """Undirected spatial neighbour pairs (i < j not required, each pair once)."""
    if data.grid_shape is not None:
        return _grid_edges(*data.grid_shape, data.n_frames)
    if data.faces is not None and len(data.faces):
        f = data.faces
        pairs = np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        pairs = np.unique(np.sort(pairs, axis=1), axis=0)
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        return pairs[:, 0], pairs[:, 1]
    from scipy.spatial import cKDTree

    pts = data.positions
    times = data.sample_times()
    if times is not None:
        pts = np.column_stack([pts, times])
    k = min(knn + 1, data.n_samples)
    _, idx = cKDTree(pts).query(pts, k=k)
    i = np.repeat(np.arange(data.n_samples), k - 1)
    j = idx[:, 1:].ravel()
    keep = i != j
    pairs = np.unique(np.sort(np.column_stack([i[keep], j[keep]]), axis=1), axis=0)
    return pairs[:, 0], pairs[:, 1]


def _grid_edges(rows: int, cols: int, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """4-neighbours within each frame, and each texel to itself in the next frame."""
    per = rows * cols
    idx = np.arange(per).reshape(rows, cols)
    right = (idx[:, :-1].ravel(), idx[:, 1:].ravel())
    down = (idx[:-1, :].ravel(), idx[1:, :].ravel())
    ii, jj = [], []
    for f in range(frames):
        base = f * per
        ii += [right[0] + base, down[0] + base]
        jj += [right[1] + base, down[1] + base]
        if f + 1 < frames:
            ii.append(np.arange(per) + base)
            jj.append(np.arange(per) + base + per)
    return np.concatenate(ii), np.concatenate(jj)


def solve_screened(z: sp.csr_matrix, samples: list[np.ndarray], lam: float) -> np.ndarray:
    """(C, N) solutions of (W + lam L_z) u_c = w_c on the pieces of z with paint."""
    n = z.shape[0]
    painted = np.zeros(n, dtype=bool)
    for s in samples:
        painted[s] = True
    _, piece = connected_components(z, directed=False)
    kept = np.flatnonzero(np.isin(piece, np.unique(piece[painted])))
    zk = z[kept][:, kept]
    lap = sp.diags(np.asarray(zk.sum(axis=1)).ravel()) - zk
    a = (sp.diags(painted[kept].astype(np.float64)) + lam * lap).tocsc()
    position = np.full(n, -1, dtype=np.int64)
    position[kept] = np.arange(len(kept))
    rhs = np.zeros((len(kept), len(samples)))
    for c, s in enumerate(samples):
        rhs[position[s], c] = 1.0
    sol = splu(a).solve(rhs)
    values = np.zeros((len(samples), n))
    values[:, kept] = sol.T
    return values
