"""The metallic-roughness model of glTF 2.0 and most PBR pipelines.

| parameter      | group      | range  | default | unit                                   |
|----------------|------------|--------|---------|----------------------------------------|
| base_r/g/b     | base_color | [0, 1] | 0.5     | base colour, linear (albedo of metals: F0) |
| metalness      | metalness  | [0, 1] | 0       | 0 dielectric, 1 metal                   |
| roughness      | roughness  | [0, 1] | 0.5     | perceptual roughness, alpha = r^2       |

rho = (1 - F(n.l)) (1 - F(n.v)) c_diff / pi + F(v.h) D(h; alpha) V(l, v; alpha)

* c_diff = base (1 - metalness); F0 = mix(0.04, base, metalness);
  F(c) = F0 + (1 - F0)(1 - c)^5 (Schlick).
* D is the GGX (Trowbridge-Reitz) distribution alpha^2 / (pi ((n.h)^2
  (alpha^2 - 1) + 1)^2) with alpha = roughness^2 (floored at 1e-3 so a mirror
  stays finite); V is the height-correlated Smith visibility
  0.5 / (n.l sqrt((n.v)^2 (1 - alpha^2) + alpha^2) + n.v sqrt((n.l)^2 (1 -
  alpha^2) + alpha^2)). These are glTF 2.0's, Appendix B.
* The diffuse weight differs from glTF's (1 - F(v.h)): the product of the
  Fresnel transmissions at both directions is symmetric like glTF's, and it
  keeps the directional albedo <= 1 at grazing incidence, where (1 - F(v.h))
  lets a white dielectric reflect more than it receives. At normal
  incidence both weights are (1 - F0)-like; renderings agree away from grazing.

Every factor is symmetric in (l, v), so the model is reciprocal. Edits:
colour operations on ``base_color``, ``glossiness`` on ``roughness``
(alpha / s, i.e. roughness / sqrt(s)); ``scale``/``offset`` on any group, so
a colour edit on bare metal changes its reflection (F0 is the base colour).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf._fused import srgb8_rows
from appedit_builtins.brdf.colour_edits import albedo_operations, glossiness_by_power
from appedit_viz.core.brdf import BRDFModel, ParamSpec, local_cosines

PARAMETERS = (
    ParamSpec("base_r", "base_color", 0.0, 1.0, 0.5, "albedo", "base colour red (linear)"),
    ParamSpec("base_g", "base_color", 0.0, 1.0, 0.5, "albedo", "base colour green (linear)"),
    ParamSpec("base_b", "base_color", 0.0, 1.0, 0.5, "albedo", "base colour blue (linear)"),
    ParamSpec("metalness", "metalness", 0.0, 1.0, 0.0, "", "0 dielectric, 1 metal"),
    ParamSpec("roughness", "roughness", 0.0, 1.0, 0.5, "", "perceptual roughness (alpha = r^2)"),
)
DIELECTRIC_F0 = 0.04
MIN_ALPHA = 1e-3


def ggx(cos_h: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    a2 = alpha * alpha
    c2 = np.clip(cos_h, 0.0, 1.0) ** 2
    return a2 / (np.pi * (c2 * (a2 - 1.0) + 1.0) ** 2)


def smith_visibility(cos_i: np.ndarray, cos_o: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Height-correlated Smith G / (4 cos_i cos_o) for GGX."""
    a2 = alpha * alpha
    gv = cos_i * np.sqrt(cos_o * cos_o * (1.0 - a2) + a2)
    gl = cos_o * np.sqrt(cos_i * cos_i * (1.0 - a2) + a2)
    return 0.5 / np.maximum(gv + gl, 1e-12)


def schlick(cos: np.ndarray, f0: np.ndarray) -> np.ndarray:
    return f0 + (1.0 - f0) * (1.0 - np.clip(cos, 0.0, 1.0))[..., None] ** 5


class MetallicRoughnessModel(BRDFModel):
    name = "metallic_roughness"
    description = "glTF 2.0 metallic-roughness: base colour, metalness, GGX roughness"

    def parameters(self):
        return PARAMETERS

    def evaluate(self, params, wi, wo):
        params = np.asarray(params, dtype=np.float64)
        base, metal = params[:, None, 0:3], params[:, None, 3:4]
        alpha = np.maximum(params[:, None, 4] ** 2, MIN_ALPHA)
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        ci, co, h = local_cosines(wi, wo)
        above = (ci > 0) & (co > 0)
        ci_, co_ = np.clip(ci, 0.0, 1.0), np.clip(co, 0.0, 1.0)
        f0 = DIELECTRIC_F0 + (base - DIELECTRIC_F0) * metal
        c_diff = base * (1.0 - metal)
        cos_d = np.einsum("...k,...k->...", wi, h)
        spec = (ggx(h[..., 2], alpha) * smith_visibility(ci_, co_, alpha))[..., None]
        diffuse = (1.0 - schlick(ci_, f0)) * (1.0 - schlick(co_, f0)) * c_diff / np.pi
        rho = diffuse + schlick(cos_d, f0) * spec
        return np.where(above[..., None], rho, 0.0)

    def srgb8_rows(self, params, wi, wo, intensity: float, exposure: float) -> np.ndarray:
        """``shading.srgb8(shading.radiance(...))`` of rows of local directions (N, 3),
        compiled and fused (``_metallic_roughness_jit``, run by ``_fused``): what a
        texture pass shades."""
        from appedit_builtins.brdf._metallic_roughness_jit import metallic_roughness_srgb8

        return srgb8_rows(metallic_roughness_srgb8, params, wi, wo, intensity, exposure)

    def edit_operations(self):
        return (glossiness_by_power("roughness", -0.5), *albedo_operations())

    @classmethod
    def sample_valid(cls, rng: np.random.Generator, n: int) -> np.ndarray:
        """Any base colour and metalness; roughness from near-mirror to fully rough."""
        base = rng.uniform(0.0, 1.0, (n, 3))
        metal = rng.uniform(0.0, 1.0, (n, 1))
        rough = rng.uniform(0.05, 1.0, (n, 1))
        return np.hstack([base, metal, rough])
