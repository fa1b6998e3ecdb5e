"""A non-negative appearance matrix per sample, for the methods that need one.

The Propagator's features are PCA coordinates (signed), so a non-negative
factorisation and a luminance need the unreduced appearance instead:
``rho * cos(theta_i)`` per RGB channel at a few random direction pairs (the
same sampling as Eq. 1, fewer pairs, no square root: it stays linear in the
reflectance, as a measured matrix would be).
"""

from __future__ import annotations

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.features import DEFAULT_SEED, raw_features, sample_direction_pairs

LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 weights of linear RGB


def appearance_matrix(model: BRDFModel, params: np.ndarray, n_directions: int = 16,
                      seed: int = DEFAULT_SEED) -> np.ndarray:
    """(N, 3 S) float64, >= 0: reflected radiance per direction pair and channel."""
    wi, wo = sample_direction_pairs(n_directions, seed)
    raw = raw_features(model, np.asarray(params, dtype=np.float64), wi, wo, "linear")
    # "linear" is rho * sqrt(cos); one more sqrt(cos) gives rho * cos
    cos = np.repeat(np.sqrt(np.maximum(wi[:, 2], 0.0)), 3)
    raw *= cos[None, :]
    return raw


def luminance(appearance: np.ndarray) -> np.ndarray:
    """(N,) mean luminance over the direction pairs of an ``appearance_matrix``."""
    n = appearance.shape[0]
    rgb = appearance.reshape(n, -1, 3).mean(axis=1)
    return rgb @ LUMA
