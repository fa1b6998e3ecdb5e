"""Modified Cook-Torrance BRDF, as fitted to time-varying data by Gu et al. (2006).

| parameter | group | range       | default | unit                                      |
|-----------|-------|-------------|---------|-------------------------------------------|
| kd_r/g/b  | kd    | [0, 1]      | 0.5     | diffuse albedo                            |
| ks_r/g/b  | ks    | [0, 1]      | 0.1     | specular albedo                           |
| rough     | rough | [0.01, 1]   | 0.2     | Beckmann RMS slope m (lobe width)         |
| f0        | f0    | [0.01, 1]   | 0.04    | Schlick Fresnel reflectance at normal inc. |

rho = kd / pi + ks * D(theta_h; m) * G * F(theta_d; f0) / (4 cos_i cos_o)

* D is the normalised Beckmann distribution
  exp(-tan^2 theta_h / m^2) / (pi m^2 cos^4 theta_h).
* G is the original Cook-Torrance (V-cavity) shadowing-masking term
  min(1, 2 cos_h cos_o / (wo.h), 2 cos_h cos_i / (wo.h)). It is chosen over
  Smith because it is closed-form (Smith-Beckmann needs erf and an
  approximation), symmetric in wi and wo, and, being the masking of a valid
  micro-surface, keeps the specular albedo <= ks.
* F is Schlick's f0 + (1 - f0)(1 - cos theta_d)^5 with cos theta_d = wi.h.

Every factor is symmetric in (wi, wo), so the model is reciprocal. With
kd + ks <= 1 per channel the directional albedo is <= 1 (``sample_valid``).
Edits: ``glossiness`` (rough / s), ``specular`` (scale ks) and the colour
operations on ``kd`` and ``ks``.
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf._fused import srgb8_rows
from appedit_builtins.brdf.colour_edits import (
    albedo_operations,
    glossiness_by_power,
    rgb_parameters,
)
from appedit_viz.core.brdf import BRDFModel, ParamSpec, local_cosines

PARAMETERS = (
    *rgb_parameters("kd", "kd", 0.0, 1.0, 0.5, "diffuse"),
    *rgb_parameters("ks", "ks", 0.0, 1.0, 0.1, "specular"),
    ParamSpec("rough", "rough", 0.01, 1.0, 0.2, "slope", "Beckmann RMS slope m"),
    ParamSpec("f0", "f0", 0.01, 1.0, 0.04, "", "Fresnel reflectance at normal incidence"),
)


def beckmann(cos_h: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Normalised Beckmann NDF: its projected integral over the hemisphere is 1."""
    c2 = np.clip(cos_h, 1e-6, 1.0) ** 2
    tan2 = (1.0 - c2) / c2
    return np.exp(-tan2 / m**2) / (np.pi * m**2 * c2 * c2)


def vcavity_g(cos_h, cos_i, cos_o, cos_d) -> np.ndarray:
    """Cook-Torrance shadowing-masking; symmetric in i and o."""
    k = 2.0 * cos_h / np.maximum(cos_d, 1e-12)
    return np.minimum(1.0, np.minimum(k * cos_o, k * cos_i))


def schlick(cos_d: np.ndarray, f0: np.ndarray) -> np.ndarray:
    return f0 + (1.0 - f0) * (1.0 - np.clip(cos_d, 0.0, 1.0)) ** 5


class CookTorranceModel(BRDFModel):
    name = "cook_torrance"
    description = "modified Cook-Torrance (Gu et al. 2006): Beckmann, V-cavity G, Schlick F"

    def parameters(self):
        return PARAMETERS

    def evaluate(self, params, wi, wo):
        params = np.asarray(params, dtype=np.float64)
        kd, ks = params[:, None, 0:3], params[:, None, 3:6]
        m, f0 = params[:, None, 6], params[:, None, 7]
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        ci, co, h = local_cosines(wi, wo)
        above = (ci > 0) & (co > 0)
        cos_h = h[..., 2]
        cos_d = np.einsum("...k,...k->...", wi, h)
        d = beckmann(cos_h, m)
        g = vcavity_g(cos_h, ci, co, cos_d)
        spec = d * g * schlick(cos_d, f0) / (4.0 * np.maximum(ci * co, 1e-12))
        rho = kd / np.pi + ks * spec[..., None]
        return np.where(above[..., None], rho, 0.0)

    def srgb8_rows(self, params, wi, wo, intensity: float, exposure: float) -> np.ndarray:
        """``shading.srgb8(shading.radiance(...))`` of rows of local directions (N, 3),
        compiled and fused (``_cook_torrance_jit``, run by ``_fused``): what a
        texture pass shades."""
        from appedit_builtins.brdf._cook_torrance_jit import cook_torrance_srgb8

        return srgb8_rows(cook_torrance_srgb8, params, wi, wo, intensity, exposure)

    def edit_operations(self):
        return (glossiness_by_power("rough", -1.0), *albedo_operations())

    @classmethod
    def sample_valid(cls, rng: np.random.Generator, n: int) -> np.ndarray:
        """Random energy-conserving parameters: kd + ks <= 1 per channel."""
        kd = rng.uniform(0.0, 1.0, (n, 3))
        ks = rng.uniform(0.0, 1.0, (n, 3)) * (1.0 - kd)
        rough = np.exp(rng.uniform(np.log(0.01), 0.0, (n, 1)))
        f0 = rng.uniform(0.01, 1.0, (n, 1))
        return np.hstack([kd, ks, rough, f0])
