"""``appprop``: An & Pellacini 2008, all-pairs affinities through a Nystrom approximation.

AppProp minimises, over every pair of samples,
``sum_ij w_j z_ij (e_i - g_j)^2 + lambda sum_ij z_ij (e_i - e_j)^2`` with
``z_ij = exp(-|f_i - f_j|^2 / sigma^2) exp(-|x_i - x_j|^2 / sigma_s^2)``
(appearance features f, positions x). Setting the gradient to zero gives
``(diag(Z w + 2 lambda Z 1) - 2 lambda Z) e = Z (w g)``. Z is dense (N x N),
so it is replaced by its Nystrom approximation from ``samples`` random
columns, ``Z ~ U A^+ U^T = G G^T`` (G: N x r, r <= samples), and the system
``Delta - 2 lambda G G^T`` is solved exactly with the Woodbury identity:
O(N r^2) time and O(N r) memory, no iteration.

Since the matrix maps the all-ones vector to ``Z w``, the sum of the
right-hand sides of all constraints, the influences would add up to one; but
a sample far (in appearance) from every Nystrom column has an approximate
affinity row of about zero, so its influences are about zero too: the sum is
one only where the approximation reaches, and the method does not promise it. ``lam = 0`` picks
``sum(w) / N``, An & Pellacini's balance of the two terms.
"""

from __future__ import annotations

import numpy as np

from appedit_viz.core.errors import InputError
from appedit_viz.core.methods.base import Option, PropagationMethod

EIGEN_FLOOR = 1e-10  # eigenvalues of A below this times the largest are dropped


class AppPropMethod(PropagationMethod):
    name = "appprop"
    summary = ("An & Pellacini 2008: all-pairs appearance affinities, Nystrom low-rank "
               "solve (Woodbury); its setting is the Nystrom sample count")
    options = (
        Option("samples", int, 100, "Nystrom columns (at most the number of samples)",
               2, 100_000),
        Option("sigma", float, 0.1, "appearance width (features span about 1)", 1e-4, 100.0),
        Option("sigma_s", float, 0.0, "spatial width in position units (0: no spatial term)",
               0.0, 1e9),
        Option("lam", float, 0.0, "smoothness weight (0: sum(w) / N)", 0.0, 1e9),
        Option("seed", int, 0, "seed of the Nystrom column choice", 0, 2**32 - 1),
    )
    sums_to_one = False  # see the module docstring

    def check(self, n_samples, constraints):
        super().check(n_samples, constraints)
        if self.settings["samples"] > n_samples:
            raise InputError(f"method 'appprop': option 'samples' ({self.settings['samples']}) "
                             f"exceeds the number of samples ({n_samples})")

    def _values(self, propagator, constraints, progress):
        s = self.settings
        f = np.asarray(propagator.features(progress).vectors, dtype=np.float64)
        x = propagator.dataset.positions if s["sigma_s"] > 0 else None
        n, n_c = len(f), len(constraints)
        rng = np.random.default_rng(s["seed"])
        columns = np.sort(rng.choice(n, size=s["samples"], replace=False))
        g = nystrom_factor(f, x, columns, s["sigma"], s["sigma_s"])
        progress.check()
        w = np.zeros(n)
        rhs_weights = np.zeros((n, n_c))
        for c, con in enumerate(constraints):
            w[con.samples] = 1.0
            rhs_weights[con.samples, c] = 1.0
        lam = s["lam"] if s["lam"] > 0 else w.sum() / n
        degree = g @ (g.T @ np.ones(n))
        delta = g @ (g.T @ w) + 2.0 * lam * degree
        floor = EIGEN_FLOOR * max(float(delta.max()), 1e-300)
        delta = np.maximum(delta, floor)
        rhs = g @ (g.T @ rhs_weights)  # (N, C) = Z (w g_c)
        values = woodbury_solve(delta, g, 2.0 * lam, rhs)
        return np.ascontiguousarray(values.T), {"rank": int(g.shape[1]), "lam": float(lam)}, None


def nystrom_factor(f: np.ndarray, x: np.ndarray | None, columns: np.ndarray, sigma: float,
                   sigma_s: float) -> np.ndarray:
    """G (N, r) with G G^T = U A^+ U^T, U = Z[:, columns], A = Z[columns, columns]."""
    u = affinity(f, f[columns], sigma)
    if x is not None:
        u *= affinity(x, x[columns], sigma_s)
    a = u[columns]
    a = 0.5 * (a + a.T)
    vals, vecs = np.linalg.eigh(a)
    keep = vals > EIGEN_FLOOR * vals.max()
    return u @ (vecs[:, keep] / np.sqrt(vals[keep]))


def affinity(points: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """(N, m) exp(-|p_i - c_k|^2 / width^2)."""
    d2 = ((points**2).sum(axis=1)[:, None] + (centres**2).sum(axis=1)[None, :]
          - 2.0 * points @ centres.T)
    return np.exp(-np.maximum(d2, 0.0) / width**2)


def woodbury_solve(delta: np.ndarray, g: np.ndarray, scale: float, rhs: np.ndarray) -> np.ndarray:
    """Solve (diag(delta) - scale G G^T) X = rhs with the Woodbury identity."""
    inv = 1.0 / delta
    g_scaled = g * inv[:, None]  # Delta^-1 G
    inner = np.eye(g.shape[1]) / scale - g.T @ g_scaled
    base = rhs * inv[:, None]
    correction = np.linalg.lstsq(inner, g.T @ base, rcond=None)[0]
    return base + g_scaled @ correction
