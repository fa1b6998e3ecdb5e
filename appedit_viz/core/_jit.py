"""The numba kernels of ``kernels``, at module level: numba's disk cache keys a
closure by its cell contents, so jitted functions defined inside a function
(or calling jitted closures) would be compiled again in every process.
Imported lazily by ``kernels.compiled()``: importing numba is not free, and a
process that never solves (``info``, ``demo``) should not pay it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, uint64

# Fused multiply-adds only (no reassociation, nor assumptions about NaN and
# infinity): each a*b + c is rounded once, and results stay reproducible.
CONTRACT = {"contract"}


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def cg_update(x, r, p, ap, step):  # x += step p; r -= step ap; returns |r|^2
    out = np.zeros(x.shape[1])
    for i in range(x.shape[0]):
        for q in range(x.shape[1]):
            x[i, q] += step[q] * p[i, q]
            v = r[i, q] - step[q] * ap[i, q]
            r[i, q] = v
            out[q] += v * v
    return out


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def column_dots(a, b, out):  # out[q] += sum_i a[i, q] b[i, q]
    for i in range(a.shape[0]):
        for q in range(a.shape[1]):
            out[q] += a[i, q] * b[i, q]


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def new_direction(p, z, beta):  # p = z + beta p, in place
    for i in range(p.shape[0]):
        for q in range(p.shape[1]):
            p[i, q] = z[i, q] + beta[q] * p[i, q]


# One pass per group of up to 4 columns, one kernel per group width, so no
# width test runs inside the entry loop.
# Each walks a row's entries in pairs into two sets of sums: one set would be a
# chain of dependent additions per entry, bound by the adder's latency rather
# than by memory (most on long coarse rows).
# Every index is unsigned: numba guards a signed index against negative values
# (Python's wraparound), and the guards are a large part of a product's time.
@njit(cache=True, nogil=True, fastmath=CONTRACT)
def pass4(indptr, indices, data, x, out, q, accumulate):
    one, two = uint64(1), uint64(2)
    c0, c1, c2, c3 = uint64(q), uint64(q + 1), uint64(q + 2), uint64(q + 3)
    for i in range(out.shape[0]):
        a0 = a1 = a2 = a3 = 0.0
        b0 = b1 = b2 = b3 = 0.0
        k, hi = uint64(indptr[i]), uint64(indptr[i + 1])
        while k + one < hi:
            j, v = uint64(indices[k]), data[k]
            a0 += v * x[j, c0]
            a1 += v * x[j, c1]
            a2 += v * x[j, c2]
            a3 += v * x[j, c3]
            j, v = uint64(indices[k + one]), data[k + one]
            b0 += v * x[j, c0]
            b1 += v * x[j, c1]
            b2 += v * x[j, c2]
            b3 += v * x[j, c3]
            k += two
        if k < hi:
            j, v = uint64(indices[k]), data[k]
            a0 += v * x[j, c0]
            a1 += v * x[j, c1]
            a2 += v * x[j, c2]
            a3 += v * x[j, c3]
        a0, a1, a2, a3 = a0 + b0, a1 + b1, a2 + b2, a3 + b3
        if accumulate:
            a0 += out[i, q]
            a1 += out[i, q + 1]
            a2 += out[i, q + 2]
            a3 += out[i, q + 3]
        out[i, q], out[i, q + 1], out[i, q + 2], out[i, q + 3] = a0, a1, a2, a3


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def pass3(indptr, indices, data, x, out, q, accumulate):
    one, two = uint64(1), uint64(2)
    c0, c1, c2 = uint64(q), uint64(q + 1), uint64(q + 2)
    for i in range(out.shape[0]):
        a0 = a1 = a2 = 0.0
        b0 = b1 = b2 = 0.0
        k, hi = uint64(indptr[i]), uint64(indptr[i + 1])
        while k + one < hi:
            j, v = uint64(indices[k]), data[k]
            a0 += v * x[j, c0]
            a1 += v * x[j, c1]
            a2 += v * x[j, c2]
            j, v = uint64(indices[k + one]), data[k + one]
            b0 += v * x[j, c0]
            b1 += v * x[j, c1]
            b2 += v * x[j, c2]
            k += two
        if k < hi:
            j, v = uint64(indices[k]), data[k]
            a0 += v * x[j, c0]
            a1 += v * x[j, c1]
            a2 += v * x[j, c2]
        a0, a1, a2 = a0 + b0, a1 + b1, a2 + b2
        if accumulate:
            a0 += out[i, q]
            a1 += out[i, q + 1]
            a2 += out[i, q + 2]
        out[i, q], out[i, q + 1], out[i, q + 2] = a0, a1, a2


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def pass2(indptr, indices, data, x, out, q, accumulate):
    one, two = uint64(1), uint64(2)
    c0, c1 = uint64(q), uint64(q + 1)
    for i in range(out.shape[0]):
        a0 = a1 = b0 = b1 = 0.0
        k, hi = uint64(indptr[i]), uint64(indptr[i + 1])
        while k + one < hi:
            j, v = uint64(indices[k]), data[k]
            a0 += v * x[j, c0]
            a1 += v * x[j, c1]
            j, v = uint64(indices[k + one]), data[k + one]
            b0 += v * x[j, c0]
            b1 += v * x[j, c1]
            k += two
        if k < hi:
            j, v = uint64(indices[k]), data[k]
            a0 += v * x[j, c0]
            a1 += v * x[j, c1]
        a0, a1 = a0 + b0, a1 + b1
        if accumulate:
            a0 += out[i, q]
            a1 += out[i, q + 1]
        out[i, q], out[i, q + 1] = a0, a1


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def pass1(indptr, indices, data, x, out, q, accumulate):
    one, two = uint64(1), uint64(2)
    c0 = uint64(q)
    for i in range(out.shape[0]):
        a0 = b0 = 0.0
        k, hi = uint64(indptr[i]), uint64(indptr[i + 1])
        while k + one < hi:
            a0 += data[k] * x[uint64(indices[k]), c0]
            b0 += data[k + one] * x[uint64(indices[k + one]), c0]
            k += two
        if k < hi:
            a0 += data[k] * x[uint64(indices[k]), c0]
        a0 += b0
        out[i, q] = a0 + out[i, q] if accumulate else a0


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def spmm(indptr, indices, data, x, out, accumulate):  # out (+)= M @ x
    c = out.shape[1]
    for q in range(0, c, 4):
        m = min(4, c - q)
        if m == 4:
            pass4(indptr, indices, data, x, out, q, accumulate)
        elif m == 3:
            pass3(indptr, indices, data, x, out, q, accumulate)
        elif m == 2:
            pass2(indptr, indices, data, x, out, q, accumulate)
        else:
            pass1(indptr, indices, data, x, out, q, accumulate)


# Fused products: the product runs over chunks of rows and each chunk's epilogue
# (a dot product, a Jacobi term) reads the rows just written, while they are in
# cache, instead of another numpy pass over the (n, C) blocks.
CHUNK = 256


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def spmm_dot(indptr, indices, data, x, out, own, dots):  # out = M x; dots += own . out
    n, c = out.shape
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        spmm(indptr[lo:hi + 1], indices, data, x, out[lo:hi], False)
        for i in range(lo, hi):
            for q in range(c):
                dots[q] += own[i, q] * out[i, q]


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def spmm_jacobi_dot(indptr, indices, data, y, out, scale, r, dots):
    # out = scale r + M y (scale: (n, 1)); dots += r . out
    n, c = out.shape
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        spmm(indptr[lo:hi + 1], indices, data, y, out[lo:hi], False)
        for i in range(lo, hi):
            s = scale[i, 0]
            for q in range(c):
                v = out[i, q] + s * r[i, q]
                out[i, q] = v
                dots[q] += r[i, q] * v


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def spmm_residual(indptr, indices, data, x, b, out, dots):  # out = b - M x; dots += out^2
    n, c = out.shape
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        spmm(indptr[lo:hi + 1], indices, data, x, out[lo:hi], False)
        for i in range(lo, hi):
            for q in range(c):
                v = b[i, q] - out[i, q]
                out[i, q] = v
                dots[q] += v * v


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def spmm_sweep(indptr, indices, data, x, own, b, weight, out):
    # out = own + weight (b - M x) (own: x's rows of out's rows; weight: (n, 1))
    n, c = out.shape
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        spmm(indptr[lo:hi + 1], indices, data, x, out[lo:hi], False)
        for i in range(lo, hi):
            s = weight[i, 0]
            for q in range(c):
                out[i, q] = own[i, q] + s * (b[i, q] - out[i, q])


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def gather_rows(x, index, out):  # out[i] = x[index[i]]
    for i in range(out.shape[0]):
        j = uint64(index[i])
        for q in range(out.shape[1]):
            out[i, q] = x[j, q]


@njit(cache=True, nogil=True, fastmath=CONTRACT)
def gather_rows_transposed(x, index, out):  # out[:, i] = x[index[i]]
    for i in range(out.shape[1]):
        j = uint64(index[i])
        for q in range(out.shape[0]):
            out[q, i] = x[j, q]


@njit(cache=True, nogil=True)
def mark_moved(values, shown, tolerance, moved):  # moved[i] |= any_q |v[q, i] - s[q, i]| > t
    for q in range(values.shape[0]):
        for i in range(values.shape[1]):
            if abs(values[q, i] - shown[q, i]) > tolerance:
                moved[i] = True


@njit(cache=True, nogil=True)  # no contraction: v * f + o rounds twice, as numpy's steps do
def scale_offset_clamp(old, factors, factor_of, offsets, offset_of, lows, highs, cols, out):
    # out[i, cols[t]] = old[i, t] * factors[i, factor_of[t]] + offsets[i, offset_of[t]]
    # (either term skipped where its index is -1), clamped to [lows[t], highs[t]] only
    # where the value changed, so unedited samples stay bit-exact
    for i in range(old.shape[0]):
        for t in range(old.shape[1]):
            w = old[i, t]
            v = w
            if factor_of[t] >= 0:
                v = v * factors[i, factor_of[t]]
            if offset_of[t] >= 0:
                v = v + offsets[i, offset_of[t]]
            if v != w:
                v = min(max(v, lows[t]), highs[t])
            out[i, cols[t]] = v


@njit(cache=True, nogil=True)
def pattern_positions(indptr, indices, t_indptr, t_indices, pos):
    # pos[k] = where in the pattern (indptr, indices: sorted rows) the term's entry k lies:
    # one walk along each row for the term's columns in ascending order (a canonical
    # term's are; a column below the last one starts the walk again); False (pos
    # partly written) if one lies outside the pattern
    for r in range(t_indptr.shape[0] - 1):
        first, end = indptr[r], indptr[r + 1]
        j, last = first, -1
        for k in range(t_indptr[r], t_indptr[r + 1]):
            c = t_indices[k]
            if c < last:
                j = first
            last = c
            while j < end and indices[j] < c:
                j += 1
            if j == end or indices[j] != c:
                return False
            pos[k] = j
    return True


@njit(cache=True, nogil=True)
def add_at_positions(data, l1, t_indptr, t_data, pos):
    # data[pos[k]] += t_data[k]; l1[r] += sum over row r of |t_data| (summed first)
    for r in range(t_indptr.shape[0] - 1):
        total = 0.0
        for k in range(t_indptr[r], t_indptr[r + 1]):
            data[pos[k]] += t_data[k]
            total += abs(t_data[k])
        if t_indptr[r + 1] > t_indptr[r]:
            l1[r] += total


@njit(cache=True, nogil=True)
def copy_columns(values, shown, columns):  # shown[:, columns] = values[:, columns]
    for q in range(values.shape[0]):
        for k in range(columns.shape[0]):
            i = columns[k]
            shown[q, i] = values[q, i]


# -- graph set-up: the walks scipy's and pyamg's compiled code makes holding the GIL ----
@njit(cache=True, nogil=True)
def row_degrees(indptr, indices, degree):  # entries of each row, its diagonal counted twice
    for i in range(degree.shape[0]):
        d = indptr[i + 1] - indptr[i]
        for k in range(indptr[i], indptr[i + 1]):
            if indices[k] == i:
                d += 1
                break
        degree[i] = d


@njit(cache=True, nogil=True)
def cuthill_mckee(indptr, indices, degree, seeds, order):
    # order = breadth-first walks of a symmetric pattern, each from the first unvisited
    # node of ``seeds``; the nodes one node adds come in index order, then sorted by
    # degree (stable); returns how many nodes were placed
    n = degree.shape[0]
    visited = np.zeros(n, dtype=np.bool_)
    count = 0
    for s in range(n):
        seed = seeds[s]
        if visited[seed]:
            continue
        visited[seed] = True
        order[count] = seed
        count += 1
        head = count - 1
        while head < count:
            i = order[head]
            head += 1
            first = count
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                if not visited[j]:
                    visited[j] = True
                    order[count] = j
                    count += 1
            for a in range(first + 1, count):
                v = order[a]
                d = degree[v]
                b = a
                while b > first and degree[order[b - 1]] > d:
                    order[b] = order[b - 1]
                    b -= 1
                order[b] = v
        if count == n:
            break
    return count


@njit(cache=True, nogil=True)
def component_labels(indptr, indices, labels):
    # labels[i] = connected component of node i in a symmetric pattern, numbered in order
    # of each component's first node; returns the number of components
    n = labels.shape[0]
    labels[:] = -1
    queue = np.empty(n, dtype=np.int64)
    count = 0
    for s in range(n):
        if labels[s] >= 0:
            continue
        labels[s] = count
        queue[0] = s
        head, tail = 0, 1
        while head < tail:
            i = queue[head]
            head += 1
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                if labels[j] < 0:
                    labels[j] = count
                    queue[tail] = j
                    tail += 1
        count += 1
    return count


@njit(cache=True, nogil=True)
def standard_aggregates(indptr, indices, x, roots):
    # Standard aggregation of a symmetric pattern (Vanek, Mandel & Brezina), as pyamg's:
    # 1) a node whose neighbours are all free forms an aggregate with them; 2) a node
    # still free joins a neighbour's aggregate of pass 1; 3) the rest start aggregates
    # with their free neighbours. x[i] = aggregate of node i (-1: isolated), roots[a] =
    # the node that started aggregate a; returns the number of aggregates
    n = x.shape[0]
    x[:] = 0
    next_aggregate = 1
    for i in range(n):
        if x[i] != 0:
            continue
        has_neighbours = False
        all_free = True
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            if j != i:
                has_neighbours = True
                if x[j] != 0:
                    all_free = False
                    break
        if not has_neighbours:
            x[i] = -n
        elif all_free:
            x[i] = next_aggregate
            roots[next_aggregate - 1] = i
            for k in range(indptr[i], indptr[i + 1]):
                x[indices[k]] = next_aggregate
            next_aggregate += 1
    for i in range(n):
        if x[i] != 0:
            continue
        for k in range(indptr[i], indptr[i + 1]):
            xj = x[indices[k]]
            if xj > 0:
                x[i] = -xj
                break
    next_aggregate -= 1
    for i in range(n):
        xi = x[i]
        if xi != 0:
            if xi > 0:
                x[i] = xi - 1
            elif xi == -n:
                x[i] = -1
            else:
                x[i] = -xi - 1
            continue
        x[i] = next_aggregate
        roots[next_aggregate] = i
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            if x[j] == 0:
                x[j] = next_aggregate
        next_aggregate += 1
    return next_aggregate
