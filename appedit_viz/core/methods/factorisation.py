"""``factorisation``: constrained non-negative factorisation, in the spirit of ACLS.

Lawrence et al. 2006 factor measured reflectance Y (samples x angles) into
blending weights W (samples x terms) and basis BRDFs H with Alternating
Constrained Least Squares: non-negativity, a *unity* penalty pulling each
row of W to sum to one, a *sparsity* penalty, and value constraints that
fix chosen entries of W. The paper's Sec. 7 uses it with one term per
constraint and reads column c of W as constraint c's influence.

Here, with as many terms as constraints:

* Y is the non-negative appearance matrix of ``appearance.py`` (reflected
  radiance at a few direction pairs), not the measured BRDF tables;
* each half-step is a non-negative least-squares solve by scikit-learn's
  coordinate descent (``non_negative_factorization`` with the other factor
  fixed), H starting at the mean appearance under each constraint's strokes;
* unity is the ACLS penalty written as one extra column: Y gets a column of
  ``unity`` and H a row of ``unity``, so the W step also minimises
  ``unity^2 (sum_c w_ic - 1)^2``;
* sparsity is scikit-learn's L1 penalty on W (``alpha_W``), not ACLS's
  penalty towards a single term;
* the value constraints are the painted samples' rows of W, fixed to their
  constraint after every W step; there are no shade-tree curves and no
  reduction of H to 1-D curves.

The reported influences are W's rows divided by their sums (a row of zeros,
never reached, becomes uniform), so they add up to one.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.decomposition import non_negative_factorization  # at import: not in the timing

from appedit_viz.core.methods.appearance import appearance_matrix
from appedit_viz.core.methods.base import Option, PropagationMethod, stroke_means


class FactorisationMethod(PropagationMethod):
    name = "factorisation"
    summary = ("ACLS-style non-negative factorisation (scikit-learn NNLS), one term per "
               "constraint, painted rows fixed, unity and sparsity penalties")
    options = (
        Option("iterations", int, 10, "alternations of the W and H steps", 1, 1000),
        Option("unity", float, 1.0, "weight of the rows-sum-to-one penalty", 0.0, 1e6),
        Option("sparsity", float, 0.0, "L1 penalty on the weights (scikit-learn alpha_W)",
               0.0, 1e6),
        Option("directions", int, 16, "direction pairs of the appearance matrix", 1, 1000),
    )
    sums_to_one = True

    def _values(self, propagator, constraints, progress):
        y = appearance_matrix(propagator.model, propagator.dataset.params,
                              self.settings["directions"], propagator.settings.feature_seed)
        y /= max(float(y.mean()), 1e-12)  # entries O(1), so the penalties mean the same anywhere
        n, n_c = len(y), len(constraints)
        unity = self.settings["unity"]
        y_aug = np.hstack([y, np.full((n, 1), unity)])
        h = np.maximum(stroke_means(y, constraints), 1e-6)
        w = np.zeros((n, n_c))
        painted = [(c, con.samples) for c, con in enumerate(constraints)]
        with warnings.catch_warnings():  # inner NNLS iterations are capped on purpose
            warnings.simplefilter("ignore")
            for _ in range(self.settings["iterations"]):
                progress.check()
                h_aug = np.hstack([h, np.full((n_c, 1), unity)])
                w, _, _ = non_negative_factorization(
                    y_aug, H=h_aug, n_components=n_c, update_H=False, solver="cd",
                    alpha_W=self.settings["sparsity"], alpha_H=0.0, l1_ratio=1.0,
                    max_iter=50, tol=1e-4)
                _fix_rows(w, painted)
                ht, _, _ = non_negative_factorization(
                    y.T, H=w.T.copy(), n_components=n_c, update_H=False, solver="cd",
                    max_iter=50, tol=1e-4)
                h = ht.T
        total = w.sum(axis=1, keepdims=True)
        u = np.where(total > 0, w / np.where(total > 0, total, 1.0), 1.0 / n_c)
        residual = float(np.linalg.norm(y - w @ h) / max(np.linalg.norm(y), 1e-300))
        return np.ascontiguousarray(u.T), {"relative_residual": residual}, None


def _fix_rows(w: np.ndarray, painted) -> None:
    """The value constraints: a painted sample belongs to its constraint only."""
    for c, samples in painted:
        w[samples] = 0.0
        w[samples, c] = 1.0
