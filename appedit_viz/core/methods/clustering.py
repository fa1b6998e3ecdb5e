"""``kmeans`` and ``cmeans``: clustering with as many clusters as constraints (Sec. 7).

The paper's comparison: cluster the appearance features into C clusters,
cluster c initialised at the mean feature under constraint c's strokes, and
read cluster c as constraint c's region. k-means gives a hard 0/1
influence; fuzzy c-means (Bezdek's, fuzzifier m) gives memberships that
add up to one at every sample. Neither fixes the painted samples: that is
the baseline the paper argues against (a stroke can end up outside its own
cluster when the region's materials differ).
"""

from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans  # at import: not in the timing

from appedit_viz.core.methods.base import Option, PropagationMethod, stroke_means


class KMeansMethod(PropagationMethod):
    name = "kmeans"
    summary = "k-means (scikit-learn), one cluster per constraint, seeded at the strokes' means"
    options = (
        Option("max_iter", int, 300, "Lloyd iterations at most", 1, 100_000),
        Option("tol", float, 1e-4, "relative change of the centres that stops it", 0.0, 1.0),
    )
    sums_to_one = True  # one-hot

    def _values(self, propagator, constraints, progress):
        x = propagator.features(progress).vectors
        seeds = stroke_means(x, constraints).astype(x.dtype)
        km = KMeans(n_clusters=len(constraints), init=seeds, n_init=1,
                    max_iter=self.settings["max_iter"], tol=self.settings["tol"])
        labels = km.fit_predict(x)
        values = np.zeros((len(constraints), len(x)))
        values[labels, np.arange(len(x))] = 1.0
        return values, {"iterations": int(km.n_iter_), "inertia": float(km.inertia_)}, None


class CMeansMethod(PropagationMethod):
    name = "cmeans"
    summary = "fuzzy c-means (numpy), one cluster per constraint, seeded at the strokes' means"
    options = (
        Option("m", float, 2.0, "fuzzifier (> 1; larger is softer)", 1.05, 10.0),
        Option("max_iter", int, 100, "iterations at most", 1, 10_000),
        Option("tol", float, 1e-5, "largest change of a membership that stops it", 0.0, 1.0),
    )
    sums_to_one = True

    def _values(self, propagator, constraints, progress):
        x = np.asarray(propagator.features(progress).vectors, dtype=np.float64)
        centres = stroke_means(x, constraints)
        m, tol = self.settings["m"], self.settings["tol"]
        u = fuzzy_memberships(x, centres, m)
        it = 0
        for it in range(1, self.settings["max_iter"] + 1):  # noqa: B007 (reported below)
            progress.check()
            w = u**m
            centres = (w @ x) / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
            new = fuzzy_memberships(x, centres, m)
            change = float(np.abs(new - u).max())
            u = new
            if change <= tol:
                break
        return u, {"iterations": it}, None


def fuzzy_memberships(x: np.ndarray, centres: np.ndarray, m: float) -> np.ndarray:
    """(C, N) u_ci = 1 / sum_j (d_ci / d_ji)^(2/(m-1)); a sample on a centre gets 1 there."""
    d2 = ((x[None, :, :] - centres[:, None, :]) ** 2).sum(axis=2)  # (C, N)
    d2 = np.maximum(d2, 1e-300)
    # u_c = d_c^(-p) / sum_j d_j^(-p), computed stably from the smallest distance
    p = 1.0 / (m - 1.0)
    ratio = (d2.min(axis=0, keepdims=True) / d2) ** p
    return ratio / ratio.sum(axis=0, keepdims=True)
