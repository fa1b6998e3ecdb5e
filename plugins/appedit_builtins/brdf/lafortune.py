"""Lafortune BRDF with one or more lobes (RGB diffuse and lobe albedos).

| parameter            | group  | range          | default | unit                 |
|----------------------|--------|----------------|---------|----------------------|
| kd_r/g/b             | kd     | [0, 1]         | 0.3     | diffuse albedo       |
| ks_r/g/b (ksK_*)     | ks(K)  | [0, 10]        | 0.2     | lobe albedo          |
| cxy (cxyK)           | cxy    | [-1, 1]        | -0.577  | lobe direction, x=y  |
| cz (czK)             | cz     | [-1, 1]        | 0.577   | lobe direction, z    |
| n (nK)               | n      | [0.5, 1e6]     | 100     | lobe exponent        |

Lobe 1 uses the names of the MERL fits in ``shared/data`` (``ks_r .. n``);
lobe K > 1 appends K (``ks2_r``, ``cxy2``, ...). Groups ``cxy``, ``cz`` and
``n`` span all lobes, so "sharpen the highlight" scales every exponent.

rho = kd / pi + sum_lobes ks * (n + 2) / (2 pi) * max(0, d / d_max)^n,
d = cxy (x_i x_o + y_i y_o) + cz z_i z_o, d_max = max(|cxy|, |cz|).
The MERL fits store (cxy, cxy, cz) as a unit vector and do not state their
normalisation; we use unit-peak lobes with the Phong-style (n + 2) / 2 pi
energy factor, so a lobe's albedo is about ks at normal incidence.
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.colour_edits import (
    albedo_operations,
    glossiness_by_power,
    rgb_parameters,
)
from appedit_viz.core.brdf import BRDFModel, ParamSpec
from appedit_viz.core.errors import InputError


def lobe_parameters(k: int) -> tuple[ParamSpec, ...]:
    s = "" if k == 1 else str(k)
    ks = "ks" if k == 1 else f"ks{k}"
    return (
        *rgb_parameters(ks, ks, 0.0, 10.0, 0.2, f"lobe {k}"),
        ParamSpec(f"cxy{s}", "cxy", -1.0, 1.0, -0.577, "", f"lobe {k} direction x, y"),
        ParamSpec(f"cz{s}", "cz", -1.0, 1.0, 0.577, "", f"lobe {k} direction z"),
        ParamSpec(f"n{s}", "n", 0.5, 1.0e6, 100.0, "", f"lobe {k} exponent"),
    )

DIFFUSE = rgb_parameters("kd", "kd", 0.0, 1.0, 0.3, "diffuse")

class LafortuneModel(BRDFModel):
    name = "lafortune"
    description = "Lafortune et al. (1997) generalised cosine lobes, RGB"

    def __init__(self, lobes: int = 1):
        if lobes < 1:
            raise ValueError("a Lafortune model needs at least one lobe")
        self.lobes = lobes
        self._params = DIFFUSE + tuple(p for k in range(1, lobes + 1) for p in lobe_parameters(k))

    @classmethod
    def for_param_names(cls, names):
        names = tuple(names)
        extra = len(names) - 3
        if extra <= 0 or extra % 6:
            raise InputError(
                f"param_names {list(names)} do not match model 'lafortune' "
                "(kd_r kd_g kd_b, then 6 per lobe: ks_r ks_g ks_b cxy cz n)"
            )
        model = cls(extra // 6)
        if names != model.param_names:
            raise InputError(
                f"param_names {list(names)} do not match model 'lafortune' with "
                f"{model.lobes} lobe(s), which expects {list(model.param_names)}"
            )
        return model

    def parameters(self):
        return self._params

    def evaluate(self, params, wi, wo):
        params = np.asarray(params, dtype=np.float64)
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        above = (wi[..., 2] > 0) & (wo[..., 2] > 0)
        planar = wi[..., 0] * wo[..., 0] + wi[..., 1] * wo[..., 1]
        normal = wi[..., 2] * wo[..., 2]
        shape = np.broadcast_shapes((len(params), 1), above.shape)
        rho = np.broadcast_to(params[:, None, 0:3] / np.pi, shape + (3,)).copy()
        for k in range(self.lobes):
            base = 3 + 6 * k
            ks = params[:, None, base : base + 3]
            cxy, cz, n = (params[:, None, base + j] for j in (3, 4, 5))
            d_max = np.maximum(np.maximum(np.abs(cxy), np.abs(cz)), 1e-12)
            d = np.clip((cxy * planar + cz * normal) / d_max, 0.0, 1.0)
            with np.errstate(divide="ignore"):
                lobe = np.where(d > 0, np.exp(n * np.log(np.maximum(d, 1e-300))), 0.0)
            rho += ks * ((n + 2.0) / (2.0 * np.pi) * lobe)[..., None]
        return np.where(above[..., None], rho, 0.0)

    def edit_operations(self):
        """glossiness multiplies every exponent by s^2 (lobe width ~ 1/sqrt(n))."""
        return (glossiness_by_power("n", 2.0), *albedo_operations())

    def sample_valid(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Random parameters whose directional albedo is <= 1.

        A lobe with |(cxy, cxy, cz) / d_max| <= 1 integrates to at most
        ks (n + 2) / (n + 1), so kd + sum of those bounds <= 1 per channel.
        """
        kd = rng.uniform(0.0, 1.0, (n, 3))
        share = rng.dirichlet(np.ones(self.lobes + 1), n)[:, : self.lobes, None]
        budget = (1.0 - kd)[:, None, :] * share
        cols = [kd]
        for k in range(self.lobes):
            cz = rng.uniform(0.3, 1.0, (n, 1))
            cxy = -cz * rng.uniform(0.7, 1.0, (n, 1))
            exponent = np.exp(rng.uniform(np.log(0.5), np.log(1e4), (n, 1)))
            ks = rng.uniform(0.0, 1.0, (n, 3)) * budget[:, k] * (exponent + 1) / (exponent + 2)
            cols += [ks, cxy, cz, exponent]
        return np.hstack(cols)
