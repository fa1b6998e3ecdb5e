"""The conformance kit (``appedit_viz.testing``) over every installed BRDF model.

``installed_brdf_model`` and ``conformance_rng`` come from the kit's pytest
plugin (the ``pytest11`` entry point), as in a third party's test suite.
"""

from __future__ import annotations

import numpy as np
import pytest

from appedit_viz import testing as kit


def test_schema(installed_brdf_model):
    kit.check_schema(installed_brdf_model)


def test_shapes_and_dtype(installed_brdf_model, conformance_rng):
    kit.check_shapes(installed_brdf_model, conformance_rng)


def test_non_negative_and_black_below(installed_brdf_model, conformance_rng):
    kit.check_non_negative(installed_brdf_model, conformance_rng)


def test_reciprocity(installed_brdf_model, conformance_rng):
    kit.check_reciprocity(installed_brdf_model, conformance_rng)


def test_directional_albedo_at_most_one(installed_brdf_model, conformance_rng):
    params = kit.valid_params(installed_brdf_model, conformance_rng, 6)
    if params is None:
        pytest.skip(f"model '{installed_brdf_model.name}' offers no sample_valid draws")
    assert kit.check_albedo(installed_brdf_model, params).max() <= 1 + kit.ALBEDO_TOL


def test_edit_operations_keep_range(installed_brdf_model, conformance_rng):
    model = installed_brdf_model
    # scale and offset accept every group, at two values each at least
    assert kit.check_edits_stay_in_range(model, conformance_rng) >= 2 * len(model.groups)


def test_neutral_edits_are_bit_exact_identity(installed_brdf_model, conformance_rng):
    assert kit.check_neutral_edits_are_identity(installed_brdf_model, conformance_rng) >= 2


def test_every_builtin_model_is_installed_and_offers_valid_draws(installed_brdf_model):
    if not type(installed_brdf_model).__module__.startswith("appedit_builtins."):
        pytest.skip("a third-party model")
    draws = installed_brdf_model.sample_valid(np.random.default_rng(0), 3)
    assert draws is not None and installed_brdf_model.check_params(draws) is None
