"""Conformance kit for BRDF plugins: what every model must satisfy.

The checks run over every installed model (``REGISTRY.names("brdf")``), so a
third-party plugin is covered as soon as it is installed. A plugin author can
also call the ``check_*`` functions on an instance directly.

* schema: unique names, defaults inside the ranges, groups cover all columns;
* ``evaluate``: shape (N, S, 3) and float dtype for (S, 3) and (N, S, 3)
  directions, both agreeing; finite and non-negative; 0 below the surface;
* reciprocity rho(wi, wo) = rho(wo, wi);
* directional albedo <= 1 for the model's ``sample_valid(rng, n)`` draws,
  by quadrature in half-vector space (dense near the specular peak);
* every edit operation keeps parameters in range, and its neutral value
  (scale 1, offset 0, hue 0, ...) is the identity bit-exactly.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.edits import Constraint, EditPlan, ParamEdit, operations_of
from appedit_viz.plugins import REGISTRY, brdf_model

MODEL_NAMES = REGISTRY.names("brdf")
N_SAMPLES = 6
ALBEDO_TOL = 5e-3  # quadrature error allowed above 1
INCIDENCE_DEG = (0.0, 35.0, 65.0, 85.0)


def random_params(model: BRDFModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform in each range (log-uniform for positive ranges wider than 100x)."""
    lo, hi = model.lows, model.highs
    u = rng.random((n, model.n_params))
    wide = (lo > 0) & (hi > 100 * np.maximum(lo, 1e-300))
    safe_lo = np.where(wide, lo, 1.0)
    log_draw = np.exp(np.log(safe_lo) + u * (np.log(np.where(wide, hi, 2.0)) - np.log(safe_lo)))
    return np.clip(np.where(wide, log_draw, lo + u * (hi - lo)), lo, hi)


def valid_params(model: BRDFModel, rng: np.random.Generator, n: int) -> np.ndarray | None:
    """The model's physically valid draws, or None when it offers none."""
    sampler = getattr(model, "sample_valid", None)
    return None if sampler is None else np.asarray(sampler(rng, n), dtype=np.float64)


def hemisphere(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    v = rng.normal(size=shape + (3,))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    v[..., 2] = np.abs(v[..., 2]) + 1e-3
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def directional_albedo(model, params, theta_i: float, n_t: int = 240, n_phi: int = 160):
    """int rho(wi, wo) cos_o d omega_o per sample and channel, (N, 3).

    Integrates over half vectors h (d omega_o = 4 (wi.h) d omega_h) with
    theta_h = pi/2 t^3, so narrow lobes around the mirror direction are
    resolved down to widths of ~1e-4 rad.
    """
    t = (np.arange(n_t) + 0.5) / n_t
    th = 0.5 * np.pi * t**3
    dth = 1.5 * np.pi * t**2 / n_t
    ph = (np.arange(n_phi) + 0.5) / n_phi * 2 * np.pi
    th, ph = np.meshgrid(th, ph, indexing="ij")
    dth = np.broadcast_to(dth[:, None], th.shape)
    h = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    wi = np.array([np.sin(theta_i), 0.0, np.cos(theta_i)])
    cos_d = h @ wi
    wo = 2 * cos_d[:, None] * h - wi
    ok = (cos_d > 0) & (wo[:, 2] > 0)
    h, wo, cos_d = h[ok], wo[ok], cos_d[ok]
    weight = wo[:, 2] * 4 * cos_d * np.sin(th.ravel()[ok]) * dth.ravel()[ok] * (2 * np.pi / n_phi)
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    rho = model.evaluate(params, np.broadcast_to(wi, wo.shape), wo)
    return np.einsum("nsc,s->nc", rho, weight)


# -- checks usable on any instance ---------------------------------------------
def check_schema(model: BRDFModel) -> None:
    names = model.param_names
    assert len(set(names)) == len(names) > 0
    assert np.all(model.lows <= model.defaults) and np.all(model.defaults <= model.highs)
    cols = sorted(c for g in model.groups.values() for c in g)
    assert cols == list(range(model.n_params))
    assert model.check_params(model.defaults[None]) is None


def check_shapes(model: BRDFModel, rng: np.random.Generator) -> None:
    params = random_params(model, rng, N_SAMPLES)
    wi, wo = hemisphere(rng, (7,)), hemisphere(rng, (7,))
    shared = model.evaluate(params, wi, wo)
    assert shared.shape == (N_SAMPLES, 7, 3)
    assert np.issubdtype(shared.dtype, np.floating)
    per_wi = np.broadcast_to(wi, (N_SAMPLES, 7, 3))
    per = model.evaluate(params, per_wi, np.tile(wo, (N_SAMPLES, 1, 1)))
    assert per.shape == (N_SAMPLES, 7, 3)
    assert np.issubdtype(per.dtype, np.floating)
    np.testing.assert_allclose(per, shared, rtol=1e-12, atol=0)
    one = model.evaluate(params[:1], wi, wo)
    np.testing.assert_allclose(one[0], shared[0], rtol=1e-12, atol=0)


def check_non_negative(model: BRDFModel, rng: np.random.Generator) -> None:
    params = np.vstack([random_params(model, rng, N_SAMPLES), model.lows, model.highs,
                        model.defaults])
    wi, wo = hemisphere(rng, (200,)), hemisphere(rng, (200,))
    rho = model.evaluate(params, wi, wo)
    assert np.isfinite(rho).all()
    assert (rho >= 0).all()
    below = wo.copy()
    below[:, 2] *= -1
    assert np.all(model.evaluate(params, wi, below) == 0)
    assert np.all(model.evaluate(params, below, wi) == 0)


def check_reciprocity(model: BRDFModel, rng: np.random.Generator) -> None:
    params = random_params(model, rng, N_SAMPLES)
    wi, wo = hemisphere(rng, (300,)), hemisphere(rng, (300,))
    np.testing.assert_allclose(
        model.evaluate(params, wi, wo), model.evaluate(params, wo, wi), rtol=1e-9, atol=1e-12
    )


def check_albedo(model: BRDFModel, params: np.ndarray) -> np.ndarray:
    """Largest directional albedo over the incidence angles; asserts <= 1."""
    assert model.check_params(params) is None, model.check_params(params)
    albedo = np.stack([directional_albedo(model, params, np.radians(a)) for a in INCIDENCE_DEG])
    worst = albedo.max()
    assert worst <= 1.0 + ALBEDO_TOL, f"albedo {worst:.4f} > 1"
    return albedo


def edit_cases(model: BRDFModel):
    """(key, operation name, value) for every group and operation that accepts it."""
    keys = list(model.groups) + [model.param_names[0]]
    for name, op in operations_of(model).items():
        for key in keys:
            cols = model.columns(key)
            accepts = getattr(op, "accepts", None)
            if accepts is not None and accepts(model, cols):
                continue
            for value in (0.25, 4.0, -90.0, 90.0, 1.0, 0.0):
                v = np.full(len(cols), value)
                if op.check(v) is None:
                    yield key, name, v


def _plan(model, key, op, value, n_constraints=2):
    cons = [Constraint(f"c{k}", [k], [ParamEdit(key, op, value)]) for k in range(n_constraints)]
    return EditPlan(model, cons)


def check_edits_stay_in_range(model: BRDFModel, rng: np.random.Generator) -> int:
    params = random_params(model, rng, 40)
    params[:5] = model.lows
    params[5:10] = model.highs
    u = rng.random((2, len(params)))
    count = 0
    for key, op, value in edit_cases(model):
        out = _plan(model, key, op, value).apply(params, u)
        assert model.check_params(out) is None, f"{key} {op} {value[0]}: {model.check_params(out)}"
        count += 1
    return count


def check_neutral_edits_are_identity(model: BRDFModel, rng: np.random.Generator) -> int:
    params = random_params(model, rng, 30)
    u = rng.random((2, len(params)))
    count = 0
    for key, op, value in edit_cases(model):
        cols = model.columns(key)
        g = operations_of(model)[op].encode(model, cols, value)
        if np.any(g != 0):
            continue
        out = _plan(model, key, op, value).apply(params, u)
        assert np.array_equal(out, params), f"{key} {op} {value[0]} is not the identity"
        count += 1
    return count


# -- pytest over every installed model ------------------------------------------
@pytest.fixture(params=MODEL_NAMES)
def model(request) -> BRDFModel:
    return brdf_model(request.param)


@pytest.fixture
def rng(request) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(request.node.name.encode()))


def test_schema(model):
    check_schema(model)


def test_shapes_and_dtype(model, rng):
    check_shapes(model, rng)


def test_non_negative_and_black_below(model, rng):
    check_non_negative(model, rng)


def test_reciprocity(model, rng):
    check_reciprocity(model, rng)


def test_directional_albedo_at_most_one(model, rng):
    params = valid_params(model, rng, N_SAMPLES)
    if params is None:
        pytest.skip(f"model '{model.name}' has no sample_valid(rng, n)")
    check_albedo(model, params)


def test_edit_operations_keep_range(model, rng):
    assert check_edits_stay_in_range(model, rng) >= 2 * len(model.groups)


def test_neutral_edits_are_bit_exact_identity(model, rng):
    assert check_neutral_edits_are_identity(model, rng) >= 2


def test_quadrature_integrates_lambert_and_a_sharp_lobe():
    """The kit's own albedo integrator: exact answers it must reproduce."""
    from appedit_builtins.brdf.cook_torrance import CookTorranceModel

    lambert = np.array([[1.0, 0.5, 0.25, 0, 0, 0, 0.3, 0.5]])
    ct = CookTorranceModel()
    for a in INCIDENCE_DEG[:3]:
        np.testing.assert_allclose(directional_albedo(ct, lambert, np.radians(a))[0],
                                   [1.0, 0.5, 0.25], rtol=2e-3)
    # f0 = 1, smooth lobe at normal incidence: albedo = int D G (h.n) ~ 1 (G ~ 1 at m = 0.01).
    sharp = np.array([[0, 0, 0, 1.0, 1.0, 1.0, 0.01, 1.0]])
    np.testing.assert_allclose(directional_albedo(ct, sharp, 0.0)[0], 1.0, rtol=5e-3)


class _Broken(BRDFModel):
    """kd without the 1/pi and a non-reciprocal cos_i^2 factor: both must be caught."""

    name = "broken"

    def parameters(self):
        from appedit_viz.core.brdf import ParamSpec

        return tuple(ParamSpec(f"kd_{c}", "kd", 0.0, 1.0, 0.5) for c in "rgb")

    def evaluate(self, params, wi, wo):
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        shape = np.maximum(wi[..., 2], 0) ** 2 * (wo[..., 2] > 0)
        return params[:, None, :] * np.broadcast_to(shape, (len(params),) + shape.shape[-1:])[
            ..., None]


def test_the_kit_rejects_a_broken_model():
    broken, rng = _Broken(), np.random.default_rng(0)
    check_shapes(broken, rng)
    with pytest.raises(AssertionError):
        check_reciprocity(broken, rng)
    with pytest.raises(AssertionError, match="albedo"):
        check_albedo(broken, np.full((2, 3), 0.9))
