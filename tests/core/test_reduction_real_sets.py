"""Real texture sets at their real sizes, with the defaults (issue 15's accuracy rows).

Ground truth ("material"): Facade005 has an independent one, its metalness map
(metal panels vs painted facade, > 0.5). Metal030, Onyx003 and the MaterialX
wood have no material map: their two materials are the two-means clusters of
the appearance features (Eq. 2's space, one point per graph node), the split
the paper's metric itself draws. The user's brush: every 10th texel of the
material inside the left half of the map, plus a "keep" stroke (no edit) on the
other material's texels there, as in the paper's two-constraint edits.
Measured: reach (u > 0.5) on the painted material, spill (u > 0.5) and mean u on
the other, and samples left unchanged (in graph components without paint).
"""

import numpy as np
import pytest
from scipy.cluster.vq import kmeans2

from appedit_viz.core.edits import Constraint
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.reduction import ReductionSettings
from appedit_viz.materials import load_material

pytestmark = pytest.mark.slow

SETS = ["ambientcg_facade005_1k", "ambientcg_metal030", "ambientcg_onyx003_1k",
        "materialx_wood_2k"]


@pytest.fixture(scope="module", params=SETS)
def texture_set(request, shared_data):
    folder = shared_data / request.param
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    # cook_torrance, the model the material masks below were drawn in: a metalness set
    # reads as metallic_roughness by default, where 2-means splits Metal030 elsewhere
    ds, model = load_material(folder, model="cook_torrance")
    prop = Propagator(ds, model)
    return request.param, folder, ds, prop


def material_mask(name, folder, prop) -> np.ndarray:
    """(N,) bool: the texels of one material (see the module docstring)."""
    if name == "ambientcg_facade005_1k":
        from PIL import Image

        metal = np.asarray(Image.open(folder / "metallic.jpg").convert("L")).ravel()
        return metal > 127
    red = prop.reduction()
    _, labels = kmeans2(red.vectors.astype(np.float64), 2, seed=0, minit="++")
    return labels[red.node_of] == 0


def brush(ds, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cols = np.arange(ds.n_samples) % ds.grid_shape[1]
    left = cols < ds.grid_shape[1] // 2
    return np.flatnonzero(mask & left)[::10], np.flatnonzero(~mask & left)[::10]


def test_painting_one_material_reaches_it_and_stays_off_the_other(texture_set):
    name, folder, ds, prop = texture_set
    mask = material_mask(name, folder, prop)
    assert prop.reduction().ratio < 0.05  # a real reduction: nodes, not texels
    for target in (mask, ~mask):
        paint, keep = brush(ds, target)
        inf = prop.influence([Constraint("paint", paint, []), Constraint("keep", keep, [])])
        u = inf.values[0]
        reach = np.mean(u[target] > 0.5)
        spill = np.mean(u[~target] > 0.5)
        unchanged = inf.system.unconstrained_samples / ds.n_samples
        assert reach >= 0.90, (name, reach)
        assert spill <= 0.02, (name, spill)
        assert u[~target].mean() <= 0.05, (name, u[~target].mean())
        assert unchanged <= 0.005, (name, unchanged)


def test_merging_at_the_default_tolerance_matches_exact_deduplication(texture_set):
    name, folder, ds, prop = texture_set
    if ds.n_samples > 1_100_000:
        pytest.skip("the 1K sets carry this check")
    mask = material_mask(name, folder, prop)
    paint, keep = brush(ds, mask)
    con = [Constraint("paint", paint, []), Constraint("keep", keep, [])]
    merged = prop.influence(con).values
    exact = Propagator(ds, prop.model, PropagationSettings(
        reduction=ReductionSettings(tolerance=0.0))).influence(con).values
    assert np.quantile(np.abs(merged - exact), 0.99) < 0.02
