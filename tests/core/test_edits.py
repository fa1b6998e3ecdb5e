"""Edits: scale in log space, offset, clamping, 'change this but not that'."""

import numpy as np
import pytest

from appedit_builtins.brdf.ward import WardModel
from appedit_viz.core.edits import Constraint, EditBuffer, EditPlan, parse_edit

MODEL = WardModel()


def plan(*edits):
    cons = [Constraint(f"c{i}", [i], parse_edit(MODEL, e)) for i, e in enumerate(edits)]
    return EditPlan(MODEL, cons)


def test_scale_propagates_in_log_space_and_offset_linearly():
    params = np.tile(MODEL.defaults, (3, 1))
    u = np.array([[0.0, 0.5, 1.0]])
    out = plan({"kd": {"scale": [0.5, 1.0, 1.5], "offset": 0.1}}).apply(params, u)
    np.testing.assert_allclose(out[:, 0], 0.5 * 0.5 ** u[0] + 0.1 * u[0])
    np.testing.assert_allclose(out[:, 2], 0.5 * 1.5 ** u[0] + 0.1 * u[0])
    np.testing.assert_allclose(out[:, 3:], params[:, 3:])  # ks and alpha untouched


def test_constraints_combine_by_their_influences():
    params = np.tile(MODEL.defaults, (2, 1))
    u = np.array([[0.25, 1.0], [0.75, 0.0]])
    out = plan({"alpha": {"scale": 2.0}}, {"alpha": {"scale": 0.5}}).apply(params, u)
    expected = 0.15 * np.exp(0.25 * np.log(2) + 0.75 * np.log(0.5))
    np.testing.assert_allclose(out[0, 6], expected)
    np.testing.assert_allclose(out[1, 6], 0.3)


def test_a_constraint_without_an_operation_keeps_the_parameter():
    params = np.tile(MODEL.defaults, (2, 1))
    u = np.array([[0.5, 0.5], [0.5, 0.5]])
    out = plan({"ks": {"scale": 3.0}}, {}).apply(params, u)
    np.testing.assert_allclose(out[:, 3], 0.05 * 3.0**0.5)
    assert np.array_equal(out[:, :3], params[:, :3])


def test_results_are_clamped_and_untouched_samples_stay_bit_exact():
    params = np.tile(MODEL.defaults, (2, 1))
    params[1, 0] = 0.123456789123
    out = plan({"kd": {"offset": 5.0}}).apply(params, np.array([[1.0, 0.0]]))
    assert out[0, 0] == 1.0
    assert out[1].tobytes() == params[1].tobytes()


@pytest.mark.parametrize("spec, message", [
    ({"kq": {"scale": 1}}, "unknown edit key 'kq'"),
    ({"kd": {"twist": 1}}, "unknown operation 'twist'"),
    ({"kd": {"scale": [1, 2]}}, "needs 1 or 3 values"),
    ({"kd": {"scale": -1}}, "must be positive"),
    ({"kd": {"scale": "x"}}, "must be a number"),
    ({"kd": 3}, "must be an object"),
    ({"kd": {"scale": 2}, "kd_r": {"scale": 2}}, "gets 'scale' twice"),
])
def test_bad_edits_are_rejected_with_a_clear_message(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_edit(MODEL, spec)


def _random_params(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = MODEL.lows, np.minimum(MODEL.highs, 1.0)
    return lo + (hi - lo) * rng.random((n, MODEL.n_params))


def test_editing_in_place_matches_the_copy():
    params = _random_params(50)
    u = np.random.default_rng(1).random((2, 50))
    p = plan({"kd": {"scale": 3.0}}, {"alpha": {"offset": 0.4}})
    expected = p.apply(params, u)
    inplace = params.copy()
    assert p.apply(inplace, u, out=inplace) is inplace
    np.testing.assert_array_equal(inplace, expected)
    assert (expected[:, 6] == MODEL.highs[6]).any()  # clamping took part


def test_edit_buffer_matches_fresh_results_over_a_sequence_of_edits():
    """Each change rewrites only touched columns; the result equals a fresh apply."""
    params = _random_params(200)
    original = params.copy()
    u = np.random.default_rng(2).random((2, 200))
    buffer = EditBuffer(params)
    sequence = [
        plan({"kd": {"scale": 0.5}}, {}),
        plan({"ks": {"offset": 0.2}}, {"alpha": {"scale": 2.0}}),  # kd must come back
        plan({}, {}),
        plan({"kd": {"scale": [2.0, 1.0, 0.5]}}, {"ks": {"scale": 1.5}}),
    ]
    results = []
    for p in sequence:
        out = buffer.apply(p, u)
        np.testing.assert_array_equal(out, p.apply(params, u))
        assert not out.flags.writeable
        results.append(out.copy())
    # every result differs from params (and so from each other) only in edited_columns
    others = np.setdiff1d(np.arange(params.shape[1]), buffer.edited_columns)
    assert buffer.edited_columns.tolist() == [0, 1, 2, 3, 4, 5, 6]  # kd, ks, alpha
    for result in results:
        np.testing.assert_array_equal(result[:, others], params[:, others])
    fresh = EditBuffer(params)
    assert fresh.edited_columns.tolist() == []
    fresh.apply(sequence[0], u)
    fresh.apply(sequence[2], u)  # no edit: kd restored, but it was rewritten once
    assert fresh.edited_columns.tolist() == [0, 1, 2]
    rows = np.arange(0, 200, 3)
    sparse_u = np.zeros_like(u)
    sparse_u[:, rows] = u[:, rows]
    out = buffer.apply(sequence[1], sparse_u, rows)
    np.testing.assert_array_equal(out, sequence[1].apply(params, sparse_u))
    np.testing.assert_array_equal(params, original)  # the input is never written


def _numpy_edit(params: np.ndarray, u: np.ndarray, p: EditPlan) -> np.ndarray:
    """Scale then offset, clamped where changed: the arithmetic the edit promises."""
    new = params.copy()
    if "scale" in p.g:
        new *= np.exp(u.T @ p.g["scale"])
    if "offset" in p.g:
        new += u.T @ p.g["offset"]
    return np.where(new != params, np.clip(new, MODEL.lows, MODEL.highs), params)


@pytest.mark.parametrize("order", ["C", "F"])
def test_compiled_scale_and_offset_match_numpy_bit_for_bit(order):
    """The compiled pass against numpy's steps, with clamping, untouched rows (zero
    influence) and an out array that is not C-ordered (written through a block)."""
    params = np.asarray(_random_params(3000, seed=4), order=order)
    u = np.random.default_rng(5).random((2, 3000))
    u[:, ::7] = 0.0
    p = plan({"kd": {"scale": [3.0, 1.0, 0.25], "offset": -0.05}},
             {"alpha": {"offset": 0.4}, "ks": {"scale": 2.0}})
    expected = _numpy_edit(np.ascontiguousarray(params), u, p)
    out = params.copy(order=order)
    assert p.apply(params, u, out=out) is out
    np.testing.assert_array_equal(out, expected)
    np.testing.assert_array_equal(out[::7], params[::7])
    assert (out == MODEL.highs).any() and (out == MODEL.lows).any()  # both bounds clamped


def test_edits_by_blocks_of_rows_equal_one_block_bit_for_bit(monkeypatch):
    """Blocks of 7 rows (not dividing N), in place and into a copy, against one block."""
    import appedit_viz.core.edits as edits

    rng = np.random.default_rng(11)
    params = MODEL.clamp(rng.uniform(MODEL.lows, np.minimum(MODEL.highs, 1.0), (100, 7)))
    u = rng.random((2, 100))
    p = plan({"kd": {"scale": [0.5, 1.0, 1.5], "offset": 0.05}}, {"alpha": {"scale": 3.0}})
    whole = p.apply(params, u)
    monkeypatch.setattr(edits, "EDIT_BLOCK_ROWS", 7)
    assert np.array_equal(p.apply(params, u), whole)
    in_place = params.copy()
    assert np.array_equal(p.apply(in_place, u, out=in_place), whole)
    assert not np.array_equal(whole, params)
