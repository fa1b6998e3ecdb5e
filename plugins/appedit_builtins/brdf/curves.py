"""Non-parametric isotropic curve BRDF, after Lawrence et al. (2006).

| parameter      | group | range      | default          | unit                              |
|----------------|-------|------------|------------------|-----------------------------------|
| kd_r/g/b       | kd    | [0, 1]     | 0.5              | diffuse albedo                    |
| ks_r/g/b       | ks    | [0, 1]     | 0.2              | specular albedo                   |
| h000 .. h099   | h     | [0, 1000]  | Beckmann m = 0.2 | half-angle curve, 1/sr            |
| d00 .. d15     | d     | [0, 4]     | 1                | difference-angle curve, unitless  |

rho = kd / pi + ks * h(theta_h) * d(theta_d)

Sample k of ``h`` sits at theta_h = (k + 0.5) / 100 * pi / 2 and sample k of
``d`` at theta_d = (k + 0.5) / 16 * pi / 2; between samples the curves are
interpolated linearly, outside the first and last sample they are constant.
theta_h is the angle of the half vector to the normal, theta_d the angle
between wi and the half vector; both are symmetric in (wi, wo), so the model
is reciprocal.

Lawrence et al. also factor the dependence on phi_d (8 samples). It is not
modelled here: the curves are isotropic in (theta_h, theta_d), which is what
the measured materials we edit need and keeps the schema 122 wide.

Edits: ``scale``/``offset`` of the curves or of single samples (core), the
colour operations on ``kd``/``ks``, ``specular``, and ``glossiness`` on
``h``: h'(theta) = h(s * theta) with s = exp(e), which sharpens (s > 1) or
widens (s < 1) the highlight at the same peak height (so it also changes the
lobe's energy; pair it with ``specular`` to compensate).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.colour_edits import albedo_operations
from appedit_viz.core.brdf import BRDFModel, ParamSpec, local_cosines
from appedit_viz.core.edits import Operation

N_H, N_D = 100, 16
H_MAX, D_MAX = 1000.0, 4.0
THETA_H = (np.arange(N_H) + 0.5) / N_H * (np.pi / 2)
THETA_D = (np.arange(N_D) + 0.5) / N_D * (np.pi / 2)
H0, D0 = 6, 6 + N_H  # first column of each curve


def _default_h(theta: np.ndarray, m: float = 0.2) -> np.ndarray:
    c2 = np.cos(theta) ** 2
    return np.round(np.exp(-(1 - c2) / c2 / m**2) / (np.pi * m**2 * c2 * c2), 6)


def _parameters() -> tuple[ParamSpec, ...]:
    rgb = "rgb"
    kd = [ParamSpec(f"kd_{c}", "kd", 0.0, 1.0, 0.5, "albedo", f"diffuse {c}") for c in rgb]
    ks = [ParamSpec(f"ks_{c}", "ks", 0.0, 1.0, 0.2, "albedo", f"specular {c}") for c in rgb]
    h = [
        ParamSpec(f"h{k:03d}", "h", 0.0, H_MAX, float(v), "1/sr",
                  f"half-angle curve at {np.degrees(t):.2f} deg")
        for k, (t, v) in enumerate(zip(THETA_H, _default_h(THETA_H), strict=True))
    ]
    d = [
        ParamSpec(f"d{k:02d}", "d", 0.0, D_MAX, 1.0, "",
                  f"difference curve at {np.degrees(t):.2f} deg")
        for k, t in enumerate(THETA_D)
    ]
    return tuple(kd + ks + h + d)


PARAMETERS = _parameters()


def interpolate(curves: np.ndarray, theta: np.ndarray, n: int) -> np.ndarray:
    """Piecewise-linear curve values (N, S) at angles theta, clamped at the ends.

    ``curves`` is (N, n) with sample k at (k + 0.5)/n * pi/2; ``theta`` is
    (S,) or (N, S).
    """
    i0, w = _segments(theta, n, curves.shape[0])
    a = np.take_along_axis(curves, i0, axis=1)
    b = np.take_along_axis(curves, i0 + 1, axis=1)
    return a + w * (b - a)


def interpolate_columns(params: np.ndarray, first: int, theta: np.ndarray, n: int
                        ) -> np.ndarray:
    """``interpolate(params[:, first:first + n], theta, n)`` for a C-ordered ``params``,
    by one flat index into it: ``take_along_axis`` builds broadcast index arrays,
    which cost more than the interpolation."""
    i0, w = _segments(theta, n, params.shape[0])
    flat = (np.arange(len(params), dtype=np.int64) * params.shape[1] + first)[:, None] + i0
    values = params.reshape(-1)
    a = np.take(values, flat)
    return a + w * (np.take(values, flat + 1) - a)


def _segments(theta: np.ndarray, n: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Left sample index and weight of the right one, (rows, S), for angles theta."""
    f = np.clip(theta / (np.pi / 2) * n - 0.5, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(f).astype(np.int64), n - 2)
    shape = np.broadcast_shapes((rows, 1), np.shape(theta))
    return np.broadcast_to(i0, shape), np.broadcast_to(f - i0, shape)


class HalfAngleGlossiness(Operation):
    """Resample the half-angle curve at theta * s, s = exp(e) (log space)."""

    name = "glossiness"

    def check(self, value):
        return None if np.all(value > 0) else "glossiness factors must be positive"

    def encode(self, model, columns, value):
        return np.log(value)

    def accepts(self, model, columns):
        h = set(range(H0, H0 + N_H))
        return None if set(columns) <= h else "'glossiness' applies to the half-angle curve 'h'"

    def apply(self, model, params, columns, e):
        s = np.exp(e.mean(axis=1))
        rows = np.flatnonzero(s != 1.0)
        if rows.size:
            curves = params[rows, H0 : H0 + N_H]
            params[rows, H0 : H0 + N_H] = interpolate(curves, THETA_H[None] * s[rows, None], N_H)


class CurveModel(BRDFModel):
    name = "curves"
    description = "isotropic half/difference-angle curves (Lawrence et al. 2006)"

    def parameters(self):
        return PARAMETERS

    def evaluate(self, params, wi, wo):
        params = np.ascontiguousarray(params, dtype=np.float64)
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        ci, co, h = local_cosines(wi, wo)
        above = (ci > 0) & (co > 0)
        theta_h = np.arccos(np.clip(h[..., 2], -1.0, 1.0))
        theta_d = np.arccos(np.clip(np.einsum("...k,...k->...", wi, h), -1.0, 1.0))
        hv = interpolate_columns(params, H0, theta_h, N_H)
        dv = interpolate_columns(params, D0, theta_d, N_D)
        rho = params[:, None, 0:3] / np.pi + params[:, None, 3:6] * (hv * dv)[..., None]
        return np.where(above[..., None], rho, 0.0)

    def feature_rows(self, params, wi, wo, root, out):
        """Eq. 1's raw rows compiled (``_features_jit.curves_rows``): the angles and
        the curves' segments once per direction pair, as ``evaluate`` computes them."""
        from appedit_builtins.brdf._features_jit import curves_rows, eq1_weight

        wi = np.asarray(wi, dtype=np.float64)
        wo = np.asarray(wo, dtype=np.float64)
        if wi.ndim != 2 or wo.shape != wi.shape:
            return False
        ci, co, h = local_cosines(wi, wo)
        theta_h = np.arccos(np.clip(h[..., 2], -1.0, 1.0))
        theta_d = np.arccos(np.clip(np.einsum("...k,...k->...", wi, h), -1.0, 1.0))
        ih, wh = (np.ascontiguousarray(a[0]) for a in _segments(theta_h, N_H, 1))
        jd, wd = (np.ascontiguousarray(a[0]) for a in _segments(theta_d, N_D, 1))
        curves_rows(np.ascontiguousarray(params, dtype=np.float64), H0, D0, ih, wh, jd, wd,
                    (ci > 0) & (co > 0), eq1_weight(wi, root), bool(root), out)
        return True

    def edit_operations(self):
        return (HalfAngleGlossiness(), *albedo_operations())

    @staticmethod
    def specular_bound(params: np.ndarray) -> np.ndarray:
        """Upper bound of the directional albedo of h * d, per sample.

        With d omega_o = 4 cos theta_d d omega_h and cos_o <= 1 the specular
        albedo is <= 4 max(d) * 2 pi * int h(theta) sin(theta) d theta.
        """
        theta = (np.arange(4000) + 0.5) / 4000 * (np.pi / 2)
        hv = interpolate(params[:, H0 : H0 + N_H], theta, N_H)
        integral = (hv * np.sin(theta)).sum(axis=1) * (np.pi / 2 / 4000)
        return 1.01 * 8.0 * np.pi * params[:, D0 : D0 + N_D].max(axis=1) * integral

    @classmethod
    def sample_valid(cls, rng: np.random.Generator, n: int) -> np.ndarray:
        """Random smooth curves with ks chosen so that kd + ks * bound <= 1."""
        m = np.exp(rng.uniform(np.log(0.03), np.log(0.6), (n, 1)))
        c2 = np.cos(THETA_H)[None] ** 2
        h = np.exp(-(1 - c2) / c2 / m**2) / (np.pi * m**2 * c2 * c2)
        h *= np.exp(0.2 * np.sin(THETA_H[None] * rng.uniform(2, 12, (n, 1))))
        d = 1.0 + rng.uniform(0, 3, (n, 1)) * (1 - np.cos(THETA_D))[None] ** 5
        kd = rng.uniform(0.0, 1.0, (n, 3))
        out = np.hstack([kd, np.zeros((n, 3)), np.clip(h, 0, H_MAX), d])
        bound = cls.specular_bound(out)
        ks = rng.uniform(0.0, 1.0, (n, 3)) * (1 - kd) / np.maximum(bound, 1.0)[:, None]
        out[:, 3:6] = ks
        return out
