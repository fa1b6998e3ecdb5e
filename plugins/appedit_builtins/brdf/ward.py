"""Isotropic Ward BRDF.

| parameter | group | range        | default | unit                     |
|-----------|-------|--------------|---------|--------------------------|
| kd_r/g/b  | kd    | [0, 1]       | 0.5     | diffuse albedo           |
| ks_r/g/b  | ks    | [0, 1]       | 0.05    | specular albedo          |
| alpha     | alpha | [0.005, 1]   | 0.15    | RMS slope (lobe width)   |

rho = kd / pi + ks * exp(-tan^2(theta_h) / alpha^2)
      / (4 pi alpha^2 sqrt(cos theta_i cos theta_o))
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
    *rgb_parameters("ks", "ks", 0.0, 1.0, 0.05, "specular"),
    ParamSpec("alpha", "alpha", 0.005, 1.0, 0.15, "slope", "RMS slope: lobe width"),
)


class WardModel(BRDFModel):
    name = "ward"
    description = "isotropic Ward (1992): Lambertian diffuse + Gaussian specular lobe"

    def parameters(self):
        return PARAMETERS

    def evaluate(self, params, wi, wo):
        params = np.asarray(params, dtype=np.float64)
        kd, ks, alpha = params[:, None, 0:3], params[:, None, 3:6], params[:, None, 6]
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        ci, co, h = local_cosines(wi, wo)
        above = (ci > 0) & (co > 0)
        hz2 = np.clip(h[..., 2] ** 2, 1e-12, 1.0)
        tan2 = (1.0 - hz2) / hz2
        denom = 4.0 * np.pi * alpha**2 * np.sqrt(np.clip(ci * co, 1e-12, None))
        lobe = np.exp(-tan2 / alpha**2) / denom  # (N, S)
        rho = kd / np.pi + ks * lobe[..., None]
        return np.where(above[..., None], rho, 0.0)

    def feature_rows(self, params, wi, wo, root, out):
        """Eq. 1's raw rows compiled (``_features_jit.ward_rows``): tan^2 of the half
        angle and sqrt(cos_i cos_o) once per direction pair, as ``evaluate`` has them."""
        from appedit_builtins.brdf._features_jit import eq1_weight, ward_rows

        wi = np.asarray(wi, dtype=np.float64)
        wo = np.asarray(wo, dtype=np.float64)
        if wi.ndim != 2 or wo.shape != wi.shape:
            return False
        ci, co, h = local_cosines(wi, wo)
        hz2 = np.clip(h[..., 2] ** 2, 1e-12, 1.0)
        tan2 = (1.0 - hz2) / hz2
        root_cos = np.sqrt(np.clip(ci * co, 1e-12, None))
        ward_rows(np.ascontiguousarray(params, dtype=np.float64), tan2, root_cos,
                  (ci > 0) & (co > 0), eq1_weight(wi, root), bool(root), out)
        return True

    def srgb8_rows(self, params, wi, wo, intensity: float, exposure: float) -> np.ndarray:
        """``shading.srgb8(shading.radiance(...))`` of rows of local directions (N, 3),
        compiled and fused (``_ward_jit``, run by ``_fused``): what a texture pass
        shades."""
        from appedit_builtins.brdf._ward_jit import ward_srgb8

        return srgb8_rows(ward_srgb8, params, wi, wo, intensity, exposure)

    def edit_operations(self):
        """glossiness divides alpha; colour and specular edits on kd and ks."""
        return (glossiness_by_power("alpha", -1.0), *albedo_operations())

    @classmethod
    def sample_valid(cls, rng: np.random.Generator, n: int) -> np.ndarray:
        """Random parameters with kd + ks <= 1 per channel.

        Ward's lobe integrates to about ks * cos(theta_i) (less at large
        alpha), so this keeps the directional albedo <= 1.
        """
        kd = rng.uniform(0.0, 1.0, (n, 3))
        ks = rng.uniform(0.0, 1.0, (n, 3)) * (1.0 - kd)
        alpha = np.exp(rng.uniform(np.log(0.005), 0.0, (n, 1)))
        return np.hstack([kd, ks, alpha])
