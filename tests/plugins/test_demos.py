"""The procedural stand-ins of the paper's datasets: sizes, validity, ground truth.

Each generator runs at a small size (a few thousand samples); propagation
from five painted samples per region must recover the regions on the pure
(unblended) samples, and for the sequences painting in one frame must reach
the same material in every other frame.
"""

from __future__ import annotations

import os
from importlib import import_module

import numpy as np
import pytest

from appedit_viz.cli import main as cli_main
from appedit_viz.core.edits import Constraint
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import GraphSettings
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.materials import check_material, load_material

# name: (small options, expected samples at that size, paper's samples)
CASES = {
    "maple": ({"size": 48}, 48 * 48, 65_536),
    "dove": ({"size": 60}, 60 * 65, 239_700),
    "sg": ({"size": 60}, 60 * 57, 261_500),
    "steel": ({"size": 14}, 14 * 14 * 22, 495_000),
    "wood": ({"size": 16}, 16 * 16 * 14, 154_350),
    "angel": ({"size": 4000}, 4000, 178_242),
    "bird": ({"size": 50}, 50 * 67 + 2, 216_413),
}
REGIONS = {"maple": 3, "dove": 5, "sg": 5, "steel": 2, "wood": 2, "angel": 5, "bird": 6}
PURE = 0.02  # samples with blend <= PURE are scored
_CACHE: dict = {}


def params_of(name):
    opts, n, paper = CASES[name]
    return pytest.param(name, opts, n, paper, id=name)


ALL = [params_of(n) for n in CASES]


def generator(name):
    return getattr(import_module(f"appedit_builtins.demos.{name}"), f"make_{name}")


def small(name):
    """The small dataset of ``name`` (generated once per test session)."""
    if name not in _CACHE:
        _CACHE[name] = generator(name)(seed=0, **CASES[name][0])
    return _CACHE[name]


@pytest.mark.parametrize("name,opts,n,paper", ALL)
def test_size_formula_and_paper_size(name, opts, n, paper):
    module = import_module(f"appedit_builtins.demos.{name}")
    assert small(name).n_samples == n
    assert module.paper_size() == paper


@pytest.mark.parametrize("name", ["maple", "steel", "wood"])
def test_cheap_ones_generate_at_paper_size(name):
    ds = generator(name)()
    assert ds.n_samples == CASES[name][2]
    assert ds.grid_shape == {"maple": (256, 256), "steel": (150, 150), "wood": (105, 105)}[name]


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("APPEDIT_PAPER_SIZES"),
                    reason="set APPEDIT_PAPER_SIZES=1 to generate every demo at the paper's size")
@pytest.mark.parametrize("name,opts,n,paper", ALL)
def test_paper_size_generation(name, opts, n, paper):
    ds = generator(name)()
    check_material(ds)
    assert ds.n_samples == paper
    assert set(np.unique(ds.extras["labels"])) == set(range(REGIONS[name]))


@pytest.mark.parametrize("name,opts,n,paper", ALL)
def test_reproducible_per_seed(name, opts, n, paper):
    a = small(name)
    b = generator(name)(seed=0, **opts)
    c = generator(name)(seed=1, **opts)
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.extras["labels"], b.extras["labels"])
    assert np.abs(a.params - c.params).mean() > 1e-3


@pytest.mark.parametrize("name,opts,n,paper", ALL)
def test_params_valid_and_ground_truth_documented(name, opts, n, paper):
    ds = small(name)
    check_material(ds)  # names, shapes and ranges of the model
    labels, blend = ds.extras["labels"], ds.extras["blend"]
    assert labels.shape == blend.shape == (ds.n_samples,)
    assert set(np.unique(labels)) == set(range(REGIONS[name]))
    assert blend.min() == 0.0 and blend.max() < 1.0
    assert 0.0 < float((blend > PURE).mean()) < 0.5  # boundaries blend, most samples pure


def painted(ds, rng, per=5, frame=None):
    """``per`` pure samples of each region (in ``frame`` if given)."""
    labels, blend = ds.extras["labels"], ds.extras["blend"]
    ok = blend <= PURE
    if frame is not None:
        ok &= ds.frame == frame
    out = []
    for c in range(int(labels.max()) + 1):
        pool = np.flatnonzero(ok & (labels == c))
        out.append(Constraint(f"region {c}", rng.choice(pool, min(per, len(pool)), False), []))
    return out


def class_accuracy(ds, constraints, mask=None):
    prop = Propagator(ds, check_material(ds))
    influence = prop.influence(constraints)
    predicted = influence.values.argmax(axis=0)
    labels = ds.extras["labels"]
    scored = ds.extras["blend"] <= PURE if mask is None else mask
    return [float((predicted[scored & (labels == c)] == c).mean())
            for c in range(len(constraints))]


@pytest.mark.parametrize("name,opts,n,paper", ALL)
def test_propagation_recovers_regions(name, opts, n, paper):
    ds = small(name)
    accuracy = class_accuracy(ds, painted(ds, np.random.default_rng(7)))
    assert min(accuracy) >= 0.95, accuracy


@pytest.mark.parametrize("name,frame", [("steel", 11), ("wood", 7)])
def test_painting_one_frame_reaches_other_frames(name, frame):
    ds = small(name)
    constraints = painted(ds, np.random.default_rng(3), frame=frame)
    assert all((ds.frame[c.samples] == frame).all() for c in constraints)
    other = (ds.extras["blend"] <= PURE) & (ds.frame != frame)
    accuracy = class_accuracy(ds, constraints, other)
    assert min(accuracy) >= 0.95, accuracy


def test_maple_vein_edit_is_global_or_local_with_alpha():
    """Fig. 6: the vein's material also forms small spots; alpha keeps an edit on the vein."""
    ds = generator("maple")(size=64)
    labels, pure = ds.extras["labels"], ds.extras["blend"] <= PURE
    x, y = ds.positions[:, 0], ds.positions[:, 1]
    vein = (labels == 2) & (x > 0.5) & (y < 0.45)
    spots = (labels == 2) & ~vein & pure
    rng = np.random.default_rng(0)
    strokes = [Constraint(str(k), rng.choice(np.flatnonzero(m & pure), 5, False), [])
               for k, m in enumerate((vein, labels == 0, labels == 1))]
    reached = {}
    for alpha in (0.0, 0.8):
        settings = PropagationSettings(graph=GraphSettings(alpha=alpha))
        values = Propagator(ds, check_material(ds), settings).influence(strokes).values
        won = values.argmax(axis=0) == 0
        reached[alpha] = (won[vein & pure].mean(), won[spots].mean())
    assert spots.sum() >= 3
    assert reached[0.0][0] >= 0.95 and reached[0.0][1] >= 0.95  # same material everywhere
    assert reached[0.8][0] >= 0.95 and reached[0.8][1] <= 0.1  # only the painted vein


@pytest.mark.parametrize("name", ["steel", "wood"])
def test_sequences_are_frame_major_and_change_over_time(name):
    ds = small(name)
    rows, cols = ds.grid_shape
    np.testing.assert_array_equal(ds.frame, np.repeat(np.arange(ds.n_frames), rows * cols))
    later = ds.extras["labels"].reshape(ds.n_frames, -1).mean(axis=1)
    assert later[0] < 0.2 and later[-1] > 0.6  # rust / dryness spreads
    assert np.all(np.diff(later) >= -1e-9)  # and never recedes


def test_angel_mesh_refinement_is_exact_and_keeps_the_surface():
    from appedit_builtins.demos._procedural import demo_data
    from appedit_builtins.demos.angel import refine_to
    from appedit_builtins.formats.obj_mesh import read_obj

    with demo_data("spot.obj") as path:
        mesh = read_obj(path)
    assert len(mesh.faces) == 5856  # the README's Spot
    for target in (3300, 20_000):
        v, uv, f = refine_to(mesh.vertices, mesh.uv, mesh.faces, target)
        assert len(v) == len(uv) == target
        assert np.isclose(area(v, f), area(mesh.vertices, mesh.faces), rtol=1e-12)
        assert len(np.unique(f)) == target and area_min(v, f) > 0


def area(v, f):
    return float(triangle_areas(v, f).sum())


def area_min(v, f):
    return float(triangle_areas(v, f).min())


def triangle_areas(v, f):
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


def test_shipped_demo_data_are_read_through_the_package_and_a_missing_file_is_clear():
    from appedit_builtins.demos._procedural import demo_data

    with demo_data("merl_lafortune_fits.csv") as path:
        assert path.parent.name == "data" and path.parent.parent.name == "demos"
    with pytest.raises(InputError, match="demo data missing") as err, demo_data("no-such.obj"):
        pass
    assert "\n" not in str(err.value) and "no-such.obj" in str(err.value)


def test_bird_mesh_is_closed_and_outward():
    ds = small("bird")
    edges = np.sort(np.concatenate([ds.faces[:, [0, 1]], ds.faces[:, [1, 2]],
                                    ds.faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # watertight: every edge has two faces
    v, f = ds.positions, ds.faces
    signed = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6
    body = 4.0 / 3.0 * np.pi * 0.5 * 0.3 * 0.28  # the ellipsoid the bird is pushed out of
    assert signed > 0.95 * body  # positive volume: faces point outwards


def test_cli_writes_a_demo_with_its_ground_truth(tmp_path, capsys):
    out = tmp_path / "maple.npz"
    assert cli_main(["demo", "maple", "--out", str(out), "--size", "32", "--seed", "4"]) == 0
    ds, model = load_material(out)
    assert model.name == "ward" and ds.n_samples == 32 * 32
    np.testing.assert_array_equal(ds.extras["labels"], generator("maple")(32, 4).extras["labels"])


def test_too_small_and_too_large_sizes_are_rejected():
    with pytest.raises(InputError, match="size must be between 8 and 1024, got 2"):
        generator("maple")(size=2)
    with pytest.raises(InputError, match="frames must be between 2 and 88, got 1"):
        generator("steel")(size=10, frames=1)
    for name in ("maple", "dove", "bird", "steel", "wood", "sg", "patches", "chess"):
        with pytest.raises(InputError, match="size must be between"):  # before any work
            generator(name)(size=100_000)
    with pytest.raises(InputError, match="size must be between 16 and 512"):
        generator("chess")(size=8)


def test_cli_refuses_a_demo_size_that_would_take_gigabytes(tmp_path, capsys):
    out = tmp_path / "huge.npz"
    assert cli_main(["demo", "dove", "--out", str(out), "--size", "470000"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "size must be between 8 and 1880, got 470000" in err[0]
    assert not out.exists()


def test_noise_is_smooth_bounded_and_seeded():
    from appedit_builtins.demos._procedural import fbm

    t = np.linspace(0.0, 4.0, 4001)
    pts = np.column_stack([t, 0.3 * t])
    a = fbm(pts, np.random.default_rng(5), 2.0, 4)
    assert a.min() >= 0.0 and a.max() <= 1.0 and a.std() > 0.05
    assert np.abs(np.diff(a)).max() < 0.05  # continuous: tiny steps between close points
    np.testing.assert_array_equal(a, fbm(pts, np.random.default_rng(5), 2.0, 4))


def test_layered_weights_stay_a_partition_of_unity():
    from appedit_builtins.demos._procedural import cell_weights, coverage, layer, split

    rng = np.random.default_rng(0)
    pts = rng.random((5000, 2))
    w = cell_weights(pts, rng.random((9, 2)), rng.integers(0, 3, 9), 5, 0.02)
    w = split(layer(w, 3, coverage(pts[:, 0] - 0.5, 0.01)), 3, 4, pts[:, 1])
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    assert w.min() >= 0.0
    assert np.all(w[pts[:, 0] < 0.48, :3] == 0.0)  # fully covered: nothing shows through
