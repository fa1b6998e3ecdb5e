"""The paper's Sec. 7 orderings on the demo stand-ins, with the numbers asserted.

Small versions of the Fig. 12 (angel: 20,000 samples) and Fig. 13 (dove:
120 texels wide, 15,600 samples) set-ups; ``python -m benchmarks.methods``
runs them at the paper's sizes. On the angel stand-in (five clean
materials) clustering fails as in Fig. 12(d, e) only with the ``sqrt``
features; with the paper's distance (the default) k-means and c-means
separate the two regions, and the test records that too (docs/methods.md).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from appedit_viz.analysis.paper_setups import fig12, fig13
from appedit_viz.core.methods.compare import run_method
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.plugins import brdf_model, demo_generator, propagation_method

SHARED_DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data"
HAVE_SHARED = bool(os.environ.get("APPEDIT_SHARED_DATA")) or SHARED_DATA.is_dir()


def _runs(demo: str, size: int, setup, methods, max_blend: float, features: str | None = None):
    data = demo_generator(demo)(size=size)
    constraints = setup(data)
    settings = PropagationSettings()
    if features is not None:
        settings.feature_transform = features
    prop = Propagator(data, brdf_model(data.model, data.param_names), settings)
    runs = {m: run_method(propagation_method(m), prop, constraints, data.extras["labels"],
                          data.extras["blend"], max_blend) for m in methods}
    return data, runs


@pytest.mark.skipif(not HAVE_SHARED, reason="the angel needs shared/data (Spot)")
def test_fig12_appwand_keeps_the_silver_apart_where_clustering_fails():
    """sqrt features: k-means puts the hair with the silver, c-means shoes and hair."""
    _, runs = _runs("angel", 20_000, fig12, ["appwand", "kmeans", "cmeans", "factorisation"],
                    0.02, features="sqrt")
    worst = {m: r.scores["worst_accuracy"] for m, r in runs.items()}
    assert worst["appwand"] >= 0.99
    assert runs["appwand"].scores["accuracy"] >= 0.995
    for m in ("kmeans", "cmeans", "factorisation"):
        assert worst[m] < 0.5, (m, worst[m])
        assert worst["appwand"] > worst[m] + 0.4
    assert runs["kmeans"].scores["worst_class"] == 2  # the hair (gold paint)


@pytest.mark.skipif(not HAVE_SHARED, reason="the angel needs shared/data (Spot)")
def test_fig12_with_the_papers_distance_only_the_factorisation_and_image_space_fail():
    _, runs = _runs("angel", 20_000, fig12,
                    ["appwand", "kmeans", "cmeans", "factorisation", "image-space"], 0.02)
    worst = {m: r.scores["worst_accuracy"] for m, r in runs.items()}
    assert worst["appwand"] >= 0.99
    # five clean materials: two clusters seeded at the strokes find the split
    assert worst["kmeans"] >= 0.99 and worst["cmeans"] >= 0.99
    for m in ("factorisation", "image-space"):
        assert worst[m] < 0.5, (m, worst[m])


def test_fig13_image_space_does_not_isolate_the_cracks():
    data, runs = _runs("dove", 120, fig13, ["appwand", "image-space"], 0.5)
    crack = data.extras["crack"] > 0.5
    share = {m: float(np.mean(r.influence.assignment()[crack] == 0)) for m, r in runs.items()}
    assert share["appwand"] >= 0.98
    assert share["image-space"] < 0.6
    # and the gold of the dove body, far from the strokes, is reached only by appearance
    gold = runs["appwand"].scores["per_class"]["3"]["accuracy"]
    assert gold >= 0.98 and runs["image-space"].scores["per_class"]["3"]["accuracy"] < 0.2
