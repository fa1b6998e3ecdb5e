"""The conformance kit for appedit-viz plugins, for their authors' own test suites.

>>> from appedit_viz.testing import check_brdf_model, check_format
>>> check_brdf_model(MyModel())                                # doctest: +SKIP
>>> check_format(MyFormat(), tmp_path / "a.my", dataset)       # doctest: +SKIP

With pytest, the ``appedit_viz`` plugin (registered through the ``pytest11``
entry point) adds fixtures: ``conformance_rng`` (seeded per test) and
``installed_brdf_model`` (parametrised over every installed model). The kit
itself imports numpy only, so the application never depends on pytest.
"""

from appedit_viz.testing.conformance import (
    ALBEDO_TOL,
    INCIDENCE_DEG,
    check_albedo,
    check_brdf_model,
    check_edits_stay_in_range,
    check_format,
    check_neutral_edits_are_identity,
    check_non_negative,
    check_reciprocity,
    check_schema,
    check_shapes,
    directional_albedo,
    edit_cases,
    hemisphere,
    random_params,
    valid_params,
)

__all__ = [
    "ALBEDO_TOL", "INCIDENCE_DEG", "check_albedo", "check_brdf_model",
    "check_edits_stay_in_range", "check_format", "check_neutral_edits_are_identity",
    "check_non_negative", "check_reciprocity", "check_schema", "check_shapes",
    "directional_albedo", "edit_cases", "hemisphere", "random_params", "valid_params",
]
