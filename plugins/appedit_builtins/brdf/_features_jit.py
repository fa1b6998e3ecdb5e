"""Eq. 1's raw feature rows in one compiled pass per sample (``feature_rows`` of the
curve and Ward models).

Features evaluate every sample at the same S direction pairs, so whatever
depends only on the directions (half and difference angles, the curves'
interpolation segments, Ward's tan^2 and cosine product, which pairs lie
above the surface) is computed once per pair, in numpy, by the arithmetic
of the model's ``evaluate``; the kernels then do the per-sample part in the
same order and precision (float64, no contraction into fused multiply-adds),
write straight into the caller's block (no (n, S, 3) temporaries) and release
the GIL, so the feature workers run on both cores. ``evaluate`` stays the
reference: the features tests compare the two. Imported on first use.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

PI = math.pi


@njit(cache=True, nogil=True)
def _finish(rho, weight, root):
    """Eq. 1 on one clamped value: ``rho * sqrt(cos)`` or ``sqrt(rho * cos)``."""
    rho = max(rho, 0.0)
    return math.sqrt(rho * weight) if root else rho * weight


@njit(cache=True, nogil=True)
def curves_rows(params, h0, d0, ih, wh, jd, wd, above, weight, root, out):
    """out[i, 3s + c] for the curve model: kd/pi + ks * h(theta_h) d(theta_d)."""
    n_dir = ih.shape[0]
    for i in range(params.shape[0]):
        p = params[i]
        for s in range(n_dir):
            base = 3 * s
            if not above[s]:  # below the surface: rho is 0, and so is Eq. 1
                for c in range(3):
                    out[i, base + c] = 0.0
                continue
            a = p[h0 + ih[s]]
            hv = a + wh[s] * (p[h0 + ih[s] + 1] - a)
            b = p[d0 + jd[s]]
            dv = b + wd[s] * (p[d0 + jd[s] + 1] - b)
            g = hv * dv
            for c in range(3):
                out[i, base + c] = _finish(p[c] / PI + p[3 + c] * g, weight[s], root)


@njit(cache=True, nogil=True)
def ward_rows(params, tan2, root_cos, above, weight, root, out):
    """out[i, 3s + c] for Ward: kd/pi + ks exp(-tan^2/a^2) / (4 pi a^2 sqrt(ci co))."""
    n_dir = tan2.shape[0]
    for i in range(params.shape[0]):
        p = params[i]
        a2 = p[6] ** 2
        for s in range(n_dir):
            base = 3 * s
            if not above[s]:  # below the surface: rho is 0, and so is Eq. 1
                for c in range(3):
                    out[i, base + c] = 0.0
                continue
            denom = 4.0 * PI * a2 * root_cos[s]
            lobe = math.exp(-tan2[s] / a2) / denom
            for c in range(3):
                out[i, base + c] = _finish(p[c] / PI + p[3 + c] * lobe, weight[s], root)


def eq1_weight(wi: np.ndarray, root: bool) -> np.ndarray:
    """Per pair, what Eq. 1 multiplies rho by: sqrt(cos theta_i), or cos theta_i
    under the square root of the ``sqrt`` transform."""
    cos = np.ascontiguousarray(wi[:, 2], dtype=np.float64)
    return cos if root else np.sqrt(cos)
