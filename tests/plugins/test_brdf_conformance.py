"""Run the BRDF conformance kit over every installed model."""

from conformance import (  # noqa: F401  (pytest collects the imported tests and fixtures)
    model,
    rng,
    test_directional_albedo_at_most_one,
    test_edit_operations_keep_range,
    test_neutral_edits_are_bit_exact_identity,
    test_non_negative_and_black_below,
    test_quadrature_integrates_lambert_and_a_sharp_lobe,
    test_reciprocity,
    test_schema,
    test_shapes_and_dtype,
    test_the_kit_rejects_a_broken_model,
)
