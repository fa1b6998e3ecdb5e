"""The graph set-up's compiled walks (GIL released) give what scipy's and pyamg's give:
the same RCM permutation, component labels, aggregation operator, hierarchy."""

import os
import sys
import threading

import numpy as np
import pytest
import scipy.sparse as sp
from pyamg.aggregation.aggregate import standard_aggregation
from pyamg.strength import symmetric_strength_of_connection
from scipy.sparse.csgraph import connected_components
from scipy.sparse.csgraph import reverse_cuthill_mckee as scipy_rcm

from appedit_viz.core import kernels
from appedit_viz.core.graph import GraphSettings, build_graph, components_of
from appedit_viz.core.solvers import LaplacianMultigrid
from appedit_viz.core.solvers import multigrid as mg
from appedit_viz.core.threads import WORKER_NICE, lower_thread_priority


def _random_pattern(n: int, per_row: float, seed: int, diagonal: bool = True,
                    isolated: int = 0) -> sp.csr_matrix:
    """A symmetric pattern with many components (sparse rows), some rows without
    a diagonal entry and ``isolated`` rows with no entry at all."""
    a = sp.random(n, n, density=per_row / n, random_state=seed, format="csr")
    a = a + a.T
    if diagonal:
        a = a + sp.diags(np.where(np.arange(n) % 7 == 3, 0.0, 1.0))  # some diagonals absent
    a = sp.csr_matrix(a)
    a.eliminate_zeros()
    if isolated:
        keep = np.ones(n)
        keep[np.random.default_rng(seed).choice(n, isolated, replace=False)] = 0.0
        d = sp.diags(keep)
        a = sp.csr_matrix(d @ a @ d)
        a.eliminate_zeros()
    a.sort_indices()
    return a


@pytest.fixture(scope="module")
def appearance_laplacian():
    """An appearance graph's Laplacian: 3 clusters of 1500 points in 5-D."""
    rng = np.random.default_rng(11)
    centres = rng.normal(scale=6.0, size=(3, 5))
    pts = np.vstack([c + rng.normal(size=(1500, 5)) for c in centres]).astype(np.float32)
    return build_graph(pts, GraphSettings(neighbors=10, knn="exact")).laplacian()


def _patterns(appearance_laplacian):
    wide = appearance_laplacian.copy()
    wide.indices = wide.indices.astype(np.int64)
    wide.indptr = wide.indptr.astype(np.int64)
    return {
        "appearance graph": appearance_laplacian,
        "64-bit indices": wide,
        "many components": _random_pattern(3000, 1.2, seed=1),
        "no diagonal": _random_pattern(2000, 3.0, seed=2, diagonal=False),
        "isolated rows": _random_pattern(2000, 2.5, seed=3, isolated=40),
    }


def test_reverse_cuthill_mckee_is_scipys_permutation(appearance_laplacian):
    for name, pattern in _patterns(appearance_laplacian).items():
        ours = kernels.reverse_cuthill_mckee(pattern)
        theirs = scipy_rcm(pattern, symmetric_mode=True)
        assert ours.dtype == theirs.dtype, name
        np.testing.assert_array_equal(ours, theirs, err_msg=name)
        assert np.array_equal(np.sort(ours), np.arange(pattern.shape[0])), name


def test_component_labels_are_scipys_in_first_node_order(appearance_laplacian):
    for name, pattern in _patterns(appearance_laplacian).items():
        count, labels = components_of(pattern)
        n_ref, ref = connected_components(pattern, directed=False)
        _, first = np.unique(ref, return_index=True)  # scipy's, renumbered by first node
        rank = np.empty(n_ref, dtype=ref.dtype)
        rank[np.argsort(first)] = np.arange(n_ref, dtype=ref.dtype)
        assert count == n_ref, name
        assert labels.dtype == np.int32, name
        np.testing.assert_array_equal(labels, rank[ref], err_msg=name)
        assert np.all(np.diff(np.maximum.accumulate(labels)) <= 1), name  # first-node order
    assert count > 40  # the isolated rows are components of their own


def test_aggregation_is_pyamgs_standard_aggregation_of_its_strength(appearance_laplacian):
    for name, pattern in _patterns(appearance_laplacian).items():
        if name == "64-bit indices":
            continue  # pyamg's strength is compiled for 32-bit indices only
        shifted = sp.csr_matrix(pattern + sp.diags(np.full(pattern.shape[0], 0.5)))
        ours = mg.aggregation(shifted)
        theirs, _ = standard_aggregation(symmetric_strength_of_connection(shifted, theta=0.0))
        assert ours.shape == theirs.shape and ours.dtype == theirs.dtype, name
        for part in ("indptr", "indices", "data"):
            np.testing.assert_array_equal(getattr(ours, part), getattr(theirs, part),
                                          err_msg=f"{name}: {part}")
    isolated = _random_pattern(2000, 2.5, seed=3, isolated=40, diagonal=False)
    assert (np.diff(mg.aggregation(isolated).indptr) == 0).sum() >= 40  # in no aggregate


def _library_hierarchy(monkeypatch, laplacian):
    """The hierarchy built with scipy's RCM and pyamg's strength and aggregation."""
    with monkeypatch.context() as m:
        m.setattr(mg, "reverse_cuthill_mckee", lambda a: scipy_rcm(a, symmetric_mode=True))
        m.setattr(mg, "aggregation", lambda a: standard_aggregation(
            symmetric_strength_of_connection(a, theta=0.0))[0])
        return LaplacianMultigrid(laplacian, max_coarse=50)


def test_the_hierarchy_is_bit_identical_to_the_librarys(monkeypatch, appearance_laplacian):
    ours = LaplacianMultigrid(appearance_laplacian, max_coarse=50)
    theirs = _library_hierarchy(monkeypatch, appearance_laplacian)
    assert ours.levels == theirs.levels >= 3
    np.testing.assert_array_equal(ours.perm, theirs.perm)
    for a, b in [(ours.laplacian, theirs.laplacian),
                 *zip(ours.prolongators, theirs.prolongators, strict=True),
                 *zip(ours.coarse_laplacians, theirs.coarse_laplacians, strict=True)]:
        assert a.shape == b.shape
        for part in ("indptr", "indices", "data"):
            np.testing.assert_array_equal(getattr(a, part), getattr(b, part))


def test_the_walks_are_compiled_to_release_the_gil(appearance_laplacian):
    """What the GUI thread's responsiveness during a rebuild rests on (the stalls
    themselves are measured by ``benchmarks/gui.py --rebuild-only``)."""
    kernels.reverse_cuthill_mckee(appearance_laplacian)
    kernels.component_labels(appearance_laplacian)
    kernels.standard_aggregates(appearance_laplacian)
    jit = kernels.jit()
    for walk in (jit.row_degrees, jit.cuthill_mckee, jit.component_labels,
                 jit.standard_aggregates):
        assert walk.targetoptions.get("nogil") is True, walk.__name__
        assert walk.signatures, walk.__name__  # compiled (or loaded) for the types used


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread niceness")
def test_lower_thread_priority_holds_for_the_thread_and_those_it_starts():
    seen: dict[str, int] = {}

    def child():
        seen["child"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    def job():
        seen["lowered"] = lower_thread_priority()
        seen["job"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
        t = threading.Thread(target=child)
        t.start()
        t.join()

    before = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    t = threading.Thread(target=job)
    t.start()
    t.join()
    assert seen["lowered"] and seen["job"] == max(WORKER_NICE, before)
    assert seen["child"] == seen["job"]
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == before


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread niceness")
def test_split_products_run_their_second_half_at_the_callers_priority():
    """A job's half products never run on the GUI thread's helper, nor the GUI thread's
    on a job's (lowered) helper; the products agree with scipy's either way."""
    rng = np.random.default_rng(5)
    matrix = sp.random(4000, 4000, density=kernels.SPLIT_NNZ * 1.5 / 4000**2,
                       random_state=5, format="csr")
    x = rng.normal(size=(4000, 3))
    seen = {}

    def helper_niceness():
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    def job():
        lower_thread_priority()
        seen["job product"] = kernels.block_product(matrix, x)
        seen["job helper"] = kernels._helper().submit(helper_niceness).result()

    seen["own product"] = kernels.block_product(matrix, x)
    seen["own helper"] = kernels._helper().submit(helper_niceness).result()
    t = threading.Thread(target=job)
    t.start()
    t.join()
    own = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    assert seen["own helper"] == own
    assert seen["job helper"] == max(WORKER_NICE, own)
    for name in ("own product", "job product"):
        np.testing.assert_allclose(seen[name], matrix @ x, rtol=1e-12, atol=1e-12)
