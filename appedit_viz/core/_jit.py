"""The numba kernels of ``kernels``, at module level: numba's disk cache keys a
closure by its cell contents, so jitted functions defined inside a function
(or calling jitted closures) were compiled again in every process (~1 s).
Imported lazily by ``kernels.compiled()``: importing numba costs ~0.4 s.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def cg_update(x, r, p, ap, step):  # x += step p; r -= step ap; returns |r|^2
    out = np.zeros(x.shape[1])
    for i in range(x.shape[0]):
        for q in range(x.shape[1]):
            x[i, q] += step[q] * p[i, q]
            v = r[i, q] - step[q] * ap[i, q]
            r[i, q] = v
            out[q] += v * v
    return out


@njit(cache=True, nogil=True)
def new_direction(p, z, beta):  # p = z + beta p, in place
    for i in range(p.shape[0]):
        for q in range(p.shape[1]):
            p[i, q] = z[i, q] + beta[q] * p[i, q]


# One pass per group of up to 4 columns, one kernel per group width:
# a loop-invariant width test inside the entry loop cost ~20 % (measured).
@njit(cache=True, nogil=True)
def pass4(indptr, indices, data, x, out, q, accumulate):
    for i in range(out.shape[0]):
        a0 = a1 = a2 = a3 = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j, v = indices[k], data[k]
            a0 += v * x[j, q]
            a1 += v * x[j, q + 1]
            a2 += v * x[j, q + 2]
            a3 += v * x[j, q + 3]
        if accumulate:
            a0 += out[i, q]
            a1 += out[i, q + 1]
            a2 += out[i, q + 2]
            a3 += out[i, q + 3]
        out[i, q], out[i, q + 1], out[i, q + 2], out[i, q + 3] = a0, a1, a2, a3


@njit(cache=True, nogil=True)
def pass3(indptr, indices, data, x, out, q, accumulate):
    for i in range(out.shape[0]):
        a0 = a1 = a2 = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j, v = indices[k], data[k]
            a0 += v * x[j, q]
            a1 += v * x[j, q + 1]
            a2 += v * x[j, q + 2]
        if accumulate:
            a0 += out[i, q]
            a1 += out[i, q + 1]
            a2 += out[i, q + 2]
        out[i, q], out[i, q + 1], out[i, q + 2] = a0, a1, a2


@njit(cache=True, nogil=True)
def pass2(indptr, indices, data, x, out, q, accumulate):
    for i in range(out.shape[0]):
        a0 = a1 = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j, v = indices[k], data[k]
            a0 += v * x[j, q]
            a1 += v * x[j, q + 1]
        if accumulate:
            a0 += out[i, q]
            a1 += out[i, q + 1]
        out[i, q], out[i, q + 1] = a0, a1


@njit(cache=True, nogil=True)
def pass1(indptr, indices, data, x, out, q, accumulate):
    for i in range(out.shape[0]):
        a0 = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            a0 += data[k] * x[indices[k], q]
        out[i, q] = a0 + out[i, q] if accumulate else a0


@njit(cache=True, nogil=True)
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
