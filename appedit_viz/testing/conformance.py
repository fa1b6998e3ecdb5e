"""What every BRDF model and dataset format plugin must satisfy.

BRDF models (``check_brdf_model`` runs all of these):

* schema: unique names, defaults inside the ranges, groups cover all columns;
* ``evaluate``: shape (N, S, 3) and float dtype for (S, 3) and (N, S, 3)
  directions, both agreeing; finite and non-negative; 0 below the surface;
* reciprocity rho(wi, wo) = rho(wo, wi);
* directional albedo <= 1 for the model's ``sample_valid(rng, n)`` draws,
  by quadrature in half-vector space (dense near the specular peak);
* every edit operation keeps parameters in range, and its neutral value
  (scale 1, offset 0, hue 0, ...) is the identity bit-exactly.

Dataset formats (``check_format``): a written file is identified and reads
back as written; reading is repeatable and never modifies the input; writing
leaves no stray files; a malformed file is a one-line ``InputError`` naming it.

Failures raise ``AssertionError`` with a message (not bare ``assert``
statements, so the checks hold under ``python -O`` and outside pytest). The
kit needs numpy only; the pytest fixtures live in ``pytest_plugin``.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from appedit_viz.core.brdf import BRDFModel, ParamSpec
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint, EditPlan, ParamEdit, operations_of
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat

N_SAMPLES = 6
ALBEDO_TOL = 5e-3  # quadrature error allowed above 1
INCIDENCE_DEG = (0.0, 35.0, 65.0, 85.0)
EDIT_VALUES = (0.25, 4.0, -90.0, 90.0, 1.0, 0.0)  # each operation keeps those it accepts


def _expect(condition: object, message: str) -> None:
    if not condition:
        raise AssertionError(message)


def random_params(model: BRDFModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform in each range (log-uniform for positive ranges wider than 100x)."""
    lo, hi = model.lows, model.highs
    u = rng.random((n, model.n_params))
    wide = (lo > 0) & (hi > 100 * np.maximum(lo, 1e-300))
    safe_lo = np.where(wide, lo, 1.0)
    log_draw = np.exp(np.log(safe_lo) + u * (np.log(np.where(wide, hi, 2.0)) - np.log(safe_lo)))
    return np.clip(np.where(wide, log_draw, lo + u * (hi - lo)), lo, hi)


def valid_params(model: BRDFModel, rng: np.random.Generator, n: int) -> np.ndarray | None:
    """The model's physically valid draws (``sample_valid``), or None when it offers none."""
    draws = model.sample_valid(rng, n)
    return None if draws is None else np.asarray(draws, dtype=np.float64)


def hemisphere(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Random unit directions strictly above the surface, ``shape + (3,)``."""
    v = rng.normal(size=shape + (3,))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    v[..., 2] = np.abs(v[..., 2]) + 1e-3
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def directional_albedo(model: BRDFModel, params: np.ndarray, theta_i: float, n_t: int = 240,
                       n_phi: int = 160) -> np.ndarray:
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


# -- BRDF models -------------------------------------------------------------------
def check_schema(model: BRDFModel) -> None:
    names = model.param_names
    _expect(len(names) > 0, "the schema has no parameters")
    _expect(len(set(names)) == len(names), f"duplicate parameter names in {names}")
    _expect(all(isinstance(p, ParamSpec) for p in model.parameters()),
            "parameters() must return ParamSpec objects")
    _expect(np.all(model.lows <= model.defaults) and np.all(model.defaults <= model.highs),
            "a default lies outside its range")
    cols = sorted(c for g in model.groups.values() for c in g)
    _expect(cols == list(range(model.n_params)), "the groups do not cover every column once")
    problem = model.check_params(model.defaults[None])
    _expect(problem is None, f"the defaults are invalid: {problem}")


def check_shapes(model: BRDFModel, rng: np.random.Generator) -> None:
    params = random_params(model, rng, N_SAMPLES)
    wi, wo = hemisphere(rng, (7,)), hemisphere(rng, (7,))
    shared = model.evaluate(params, wi, wo)
    _expect(shared.shape == (N_SAMPLES, 7, 3), f"evaluate returned shape {shared.shape} for "
            f"(S, 3) directions, expected {(N_SAMPLES, 7, 3)}")
    _expect(np.issubdtype(shared.dtype, np.floating), f"evaluate returned dtype {shared.dtype}")
    per_wi = np.broadcast_to(wi, (N_SAMPLES, 7, 3))
    per = model.evaluate(params, per_wi, np.tile(wo, (N_SAMPLES, 1, 1)))
    _expect(per.shape == (N_SAMPLES, 7, 3), f"evaluate returned shape {per.shape} for "
            f"(N, S, 3) directions, expected {(N_SAMPLES, 7, 3)}")
    _expect(np.issubdtype(per.dtype, np.floating), f"evaluate returned dtype {per.dtype}")
    np.testing.assert_allclose(per, shared, rtol=1e-12, atol=0,
                               err_msg="per-sample and shared directions disagree")
    one = model.evaluate(params[:1], wi, wo)
    np.testing.assert_allclose(one[0], shared[0], rtol=1e-12, atol=0,
                               err_msg="one sample alone differs from the same sample in a batch")


def check_non_negative(model: BRDFModel, rng: np.random.Generator) -> None:
    params = np.vstack([random_params(model, rng, N_SAMPLES), model.lows, model.highs,
                        model.defaults])
    wi, wo = hemisphere(rng, (200,)), hemisphere(rng, (200,))
    rho = model.evaluate(params, wi, wo)
    _expect(np.isfinite(rho).all(), "evaluate returned a non-finite value")
    _expect((rho >= 0).all(), f"evaluate returned a negative value ({rho.min():g})")
    below = wo.copy()
    below[:, 2] *= -1
    _expect(np.all(model.evaluate(params, wi, below) == 0), "rho is not 0 for wo below")
    _expect(np.all(model.evaluate(params, below, wi) == 0), "rho is not 0 for wi below")


def check_reciprocity(model: BRDFModel, rng: np.random.Generator) -> None:
    params = random_params(model, rng, N_SAMPLES)
    wi, wo = hemisphere(rng, (300,)), hemisphere(rng, (300,))
    np.testing.assert_allclose(model.evaluate(params, wi, wo), model.evaluate(params, wo, wi),
                               rtol=1e-9, atol=1e-12, err_msg="rho(wi, wo) != rho(wo, wi)")


def check_albedo(model: BRDFModel, params: np.ndarray) -> np.ndarray:
    """Directional albedos (angles, N, 3) at ``INCIDENCE_DEG``; fails if any exceeds 1."""
    problem = model.check_params(params)
    _expect(problem is None, f"invalid parameters: {problem}")
    albedo = np.stack([directional_albedo(model, params, np.radians(a)) for a in INCIDENCE_DEG])
    worst = albedo.max()
    _expect(worst <= 1.0 + ALBEDO_TOL, f"albedo {worst:.4f} > 1")
    return albedo


def edit_cases(model: BRDFModel) -> Iterator[tuple[str, str, np.ndarray]]:
    """(key, operation name, value) for every group and operation that accepts it."""
    keys = list(model.groups) + [model.param_names[0]]
    for name, op in operations_of(model).items():
        for key in keys:
            cols = model.columns(key)
            if op.accepts(model, cols) is not None:
                continue
            for value in EDIT_VALUES:
                v = np.full(len(cols), value)
                if op.check(v) is None:
                    yield key, name, v


def _plan(model: BRDFModel, key: str, op: str, value: np.ndarray, n_constraints: int = 2):
    cons = [Constraint(f"c{k}", [k], [ParamEdit(key, op, value)]) for k in range(n_constraints)]
    return EditPlan(model, cons)


def check_edits_stay_in_range(model: BRDFModel, rng: np.random.Generator) -> int:
    """Applies every edit case to random, lowest and highest parameters; returns the count."""
    params = random_params(model, rng, 40)
    params[:5] = model.lows
    params[5:10] = model.highs
    u = rng.random((2, len(params)))
    count = 0
    for key, op, value in edit_cases(model):
        problem = model.check_params(_plan(model, key, op, value).apply(params, u))
        _expect(problem is None, f"{key} {op} {value[0]}: {problem}")
        count += 1
    return count


def check_neutral_edits_are_identity(model: BRDFModel, rng: np.random.Generator) -> int:
    """Every edit whose encoded g is 0 leaves the parameters bit-exact; returns the count."""
    params = random_params(model, rng, 30)
    u = rng.random((2, len(params)))
    count = 0
    for key, op, value in edit_cases(model):
        cols = model.columns(key)
        if np.any(operations_of(model)[op].encode(model, cols, value) != 0):
            continue
        out = _plan(model, key, op, value).apply(params, u)
        _expect(np.array_equal(out, params), f"{key} {op} {value[0]} is not the identity")
        count += 1
    return count


def check_brdf_model(model: BRDFModel, rng: np.random.Generator | None = None) -> dict:
    """Every BRDF check on ``model``; what was covered, for the caller to report or assert.

    ``albedo`` is the largest directional albedo, or None when the model
    offers no ``sample_valid`` draws (the energy check is then skipped).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    check_schema(model)
    check_shapes(model, rng)
    check_non_negative(model, rng)
    check_reciprocity(model, rng)
    params = valid_params(model, rng, N_SAMPLES)
    albedo = None if params is None else float(check_albedo(model, params).max())
    return {"albedo": albedo, "edit_cases": check_edits_stay_in_range(model, rng),
            "identity_cases": check_neutral_edits_are_identity(model, rng)}


# -- dataset formats ----------------------------------------------------------------
def check_format(fmt: DatasetFormat, path: str | os.PathLike,
                 dataset: MaterialDataset | None = None, rtol: float = 0.0,
                 atol: float = 0.0) -> MaterialDataset:
    """Format conformance on ``path``; returns what was read.

    With ``dataset`` the format writes it to ``path`` first (a file name the
    format identifies, in an empty folder) and what is read back must match
    it within ``rtol``/``atol`` (0: bit-exact; positions too, except for a
    grid, whose positions a format derives from its layout). Without, ``path`` is an
    existing example. A malformed sibling (``garbage-<name>``) must fail with
    an ``InputError`` that names it.
    """
    path = Path(path)
    if dataset is not None:
        _expect(fmt.can_write, f"format '{fmt.name}' cannot write, pass an existing example")
        before = set(path.parent.iterdir())
        fmt.write(path, dataset)
        stray = sorted(p.name for p in set(path.parent.iterdir()) - before - {path})
        _expect(not stray, f"writing left stray files {stray} (write atomically)")
    _expect(path.exists(), f"{path} does not exist")
    _expect(fmt.identify(path), f"format '{fmt.name}' does not identify {path.name}")
    stamp = _fingerprint(path)
    first, second = fmt.read(path), fmt.read(path)
    _expect(isinstance(first, MaterialDataset), f"read returned {type(first).__name__}")
    _expect(_fingerprint(path) == stamp, f"reading modified {path.name}")
    _expect_same(first, second, 0.0, 0.0, "reading twice")
    if dataset is not None:
        _expect_same(dataset, first, rtol, atol, "the read-back dataset")
    _check_rejects_garbage(fmt, path)
    return first


def _expect_same(a: MaterialDataset, b: MaterialDataset, rtol: float, atol: float,
                 what: str) -> None:
    _expect(a.model == b.model, f"{what}: model '{b.model}', expected '{a.model}'")
    _expect(a.param_names == b.param_names, f"{what}: param_names differ")
    _expect(a.params.shape == b.params.shape,
            f"{what}: params shape {b.params.shape}, expected {a.params.shape}")
    np.testing.assert_allclose(b.params, a.params, rtol=rtol, atol=atol,
                               err_msg=f"{what}: params differ")
    if a.grid_shape is None:  # a grid format derives positions from its own layout
        np.testing.assert_allclose(b.positions, a.positions, rtol=max(rtol, 1e-7), atol=atol,
                                   err_msg=f"{what}: positions differ")
    else:
        _expect(a.grid_shape == b.grid_shape,
                f"{what}: grid {b.grid_shape}, expected {a.grid_shape}")


def _check_rejects_garbage(fmt: DatasetFormat, path: Path) -> None:
    garbage = path.with_name(f"garbage-{path.name}")
    if path.is_dir():
        garbage.mkdir()
    else:
        garbage.write_bytes(b"\x00\xffnot a material file\n" * 4)
    try:
        fmt.read(garbage)
    except InputError as err:
        message = str(err)
        _expect("\n" not in message, f"the error for a malformed file spans lines: {message!r}")
        _expect(garbage.name in message, f"the error does not name the file: {message!r}")
    else:
        raise AssertionError(f"format '{fmt.name}' read the malformed {garbage.name} silently")


def _fingerprint(path: Path) -> str:
    """A hash of a file, or of every file under a folder (names and bytes)."""
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        digest.update(str(f.relative_to(path.parent)).encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()
