"""The compiled kernels of the hot path, against their numpy meaning (whole and split)."""

import numpy as np
import pytest
import scipy.sparse as sp

from appedit_viz.core import kernels
from appedit_viz.core.kernels import block_product


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_compiled_products_split_over_two_threads_equal_scipy(monkeypatch, dtype):
    rng = np.random.default_rng(8)
    m = sp.random(3000, 2000, density=0.01, random_state=9, format="csr", dtype=dtype)
    x = rng.normal(size=(2000, 5)).astype(dtype)
    tol = 1e-4 if dtype == np.float32 else 1e-12
    for split in (10**9, 100):  # one call, then halves (the second in the helper thread)
        monkeypatch.setattr(kernels, "SPLIT_NNZ", split)
        np.testing.assert_allclose(block_product(m, x), m @ x, rtol=tol, atol=tol)
        out = np.ones((3000, 5), dtype)
        block_product(m, x, out=out, accumulate=True)
        np.testing.assert_allclose(out, 1 + m @ x, rtol=tol, atol=tol)
        assert block_product(m, x, out=out) is out  # overwritten, not added to
        np.testing.assert_allclose(out, m @ x, rtol=tol, atol=tol)
    mixed = block_product(m, x.astype(np.float64 if dtype == np.float32 else np.float32))
    np.testing.assert_allclose(mixed, m @ x, rtol=1e-4, atol=1e-4)  # scipy fallback


@pytest.mark.parametrize("columns", [3, 5])
@pytest.mark.parametrize("split", [False, True])
def test_fused_kernels_match_numpy_in_one_call_and_in_halves(monkeypatch, columns, split):
    """Every fused kernel against its numpy meaning; ``split`` forces the two
    row halves (the second in the helper thread), where row offsets can go wrong."""
    monkeypatch.setattr(kernels, "_cores", lambda: 2)
    monkeypatch.setattr(kernels, "SPLIT_NNZ", 100 if split else 10**9)
    monkeypatch.setattr(kernels, "SPLIT_ELEMENTS", 100 if split else 10**9)
    rng = np.random.default_rng(5)
    n = 1500
    m = sp.random(n, n, density=0.01, random_state=3, format="csr")
    m = (m + m.T + sp.identity(n)).tocsr()
    x, r, p, ap, z = rng.normal(size=(5, n, columns))
    step, beta = rng.normal(size=(2, columns))
    scale = rng.random((n, 1)).astype(np.float32)
    x1, r1, p1 = x.copy(), r.copy(), p.copy()
    rr = kernels.cg_update(x1, r1, p1, ap, step)
    np.testing.assert_allclose(x1, x + p * step)
    np.testing.assert_allclose(r1, r - ap * step)
    np.testing.assert_allclose(rr, ((r - ap * step) ** 2).sum(axis=0))
    kernels.new_direction(p1, z, beta)
    np.testing.assert_allclose(p1, z + beta * p)
    product, dots = kernels.product_and_dot(m, x)
    np.testing.assert_allclose(product, m @ x, atol=1e-12)
    np.testing.assert_allclose(dots, (x * (m @ x)).sum(axis=0), rtol=1e-10)
    res, squares = kernels.residual(m, x, r)
    np.testing.assert_allclose(res, r - m @ x, atol=1e-12)
    np.testing.assert_allclose(squares, ((r - m @ x) ** 2).sum(axis=0), rtol=1e-10)
    weight = scale.astype(np.float64)
    np.testing.assert_allclose(kernels.jacobi_sweep(m, x, r, weight),
                               x + weight * (r - m @ x), atol=1e-12)
    prolong = sp.random(n, 200, density=0.02, random_state=4, format="csr", dtype=np.float32)
    coarse = rng.normal(size=(200, columns)).astype(np.float32)
    zz, rz = kernels.jacobi_plus_product(prolong, coarse, scale, r)
    expected = scale * r + (prolong @ coarse).astype(np.float64)
    np.testing.assert_allclose(zz, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(rz, (r * zz).sum(axis=0), rtol=1e-10)
    index = rng.permutation(n)[: n - 7]
    np.testing.assert_array_equal(kernels.gather_rows(x, index), x[index])
    transposed = kernels.gather_rows_transposed(x, index)
    assert transposed.flags.c_contiguous and transposed.shape == (columns, len(index))
    np.testing.assert_array_equal(transposed, x[index].T)
    np.testing.assert_allclose(kernels.column_dots(x, r), (x * r).sum(axis=0),
                               rtol=1e-10, atol=1e-10)


def test_moved_columns_equal_numpy_whole_and_split(monkeypatch):
    """The columns of two (C, N) blocks that differ by more than the tolerance anywhere:
    the one-pass kernel equals numpy's four passes, in one call and over two halves."""
    rng = np.random.default_rng(3)
    shown = rng.random((5, 4001))
    values = shown.copy()
    moved = rng.choice(4001, 300, replace=False)
    values[rng.integers(0, 5, 300), moved] += rng.choice([-1, 1], 300) * 0.01
    values[:, :50] += 0.001  # below the tolerance: not moved
    want = np.flatnonzero((np.abs(values - shown) > 0.002).any(axis=0))
    np.testing.assert_array_equal(want, np.sort(moved))
    for split in (10**9, 100):
        monkeypatch.setattr(kernels, "SPLIT_ELEMENTS", split)
        np.testing.assert_array_equal(kernels.moved_columns(values, shown, 0.002), want)
    np.testing.assert_array_equal(kernels.moved_columns(values.astype(np.float32), shown,
                                                        0.002), want)


def test_a_products_split_row_halves_its_entries_for_either_index_type():
    """The split row is the first whose entries reach half of them, with 32- and 64-bit
    index arrays alike (the half is looked up in the index's own type)."""
    rng = np.random.default_rng(2)
    m = sp.random(12000, 4000, density=0.006, format="csr", random_state=3)
    for dtype in (np.int32, np.int64):
        big = m.copy()
        big.indptr, big.indices = big.indptr.astype(dtype), big.indices.astype(dtype)
        assert big.indptr.dtype == dtype and big.nnz >= kernels.SPLIT_NNZ
        mid = kernels._entry_split(big)
        if kernels._cores() < 2:
            assert mid == 0
            continue
        assert big.indptr[mid] >= big.nnz // 2 > big.indptr[mid - 1]
        x = rng.random((4000, 3))
        np.testing.assert_allclose(block_product(big, x), big @ x, rtol=1e-12)


def test_a_term_is_added_in_a_patterns_place_exactly_or_not_at_all():
    """``add_in_pattern`` writes ``matrix + term`` (the very sum scipy forms) and the
    l1 bound raised by the term's |entries| per row; a term with an entry outside the
    pattern leaves both as they were."""
    rng = np.random.default_rng(4)
    base = sp.random(3000, 3000, density=0.004, format="csr", random_state=5)
    base = (base + base.T + sp.identity(3000)).tocsr()
    base.sort_indices()
    rows = np.zeros(3000)
    rows[rng.choice(3000, 400, replace=False)] = 1.0  # some rows, as paint's terms are
    term = (sp.diags(rows) @ base).tocsr()
    term.data = rng.normal(size=term.nnz) * (rng.random(term.nnz) < 0.7)
    term.eliminate_zeros()
    assert term.nnz > 1000
    l1 = np.asarray(abs(base).sum(axis=1)).ravel()
    matrix, bound = base.copy(), l1.copy()
    assert kernels.add_in_pattern(matrix, bound, term)
    np.testing.assert_array_equal(matrix.toarray(), (base + term).toarray())
    np.testing.assert_array_equal(matrix.indices, base.indices)  # the pattern untouched
    np.testing.assert_allclose(bound, l1 + np.asarray(abs(term).sum(axis=1)).ravel(),
                               rtol=1e-15)
    shuffled = term.copy()  # columns in any order within a row: the same sum
    for r in range(3000):
        lo, hi = shuffled.indptr[r], shuffled.indptr[r + 1]
        order = lo + rng.permutation(hi - lo)
        shuffled.indices[lo:hi], shuffled.data[lo:hi] = term.indices[order], term.data[order]
    again, again_l1 = base.copy(), l1.copy()
    assert kernels.add_in_pattern(again, again_l1, shuffled)
    np.testing.assert_array_equal(again.data, matrix.data)
    outside = term.tolil()
    outside[10, int(np.setdiff1d(np.arange(3000), base[10].indices)[0])] = 1.0
    before, before_l1 = matrix.data.copy(), bound.copy()
    assert not kernels.add_in_pattern(matrix, bound, outside.tocsr())
    np.testing.assert_array_equal(matrix.data, before)
    np.testing.assert_array_equal(bound, before_l1)


def test_columns_copied_in_place_equal_numpys_fancy_assignment():
    rng = np.random.default_rng(6)
    values, shown = rng.random((5, 50_000)), rng.random((5, 50_000))
    columns = np.flatnonzero(rng.random(50_000) < 0.6)
    expected = shown.copy()
    expected[:, columns] = values[:, columns]
    kernels.copy_columns(values, shown, columns)
    np.testing.assert_array_equal(shown, expected)
