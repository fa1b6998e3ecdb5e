"""The texture pass's compiled comparison, at module level (numba's disk cache keys a
closure by its cell contents). Imported on first use: a process that never shades a
texture pays no numba import or cache load."""

from __future__ import annotations

from numba import njit


@njit(cache=True, nogil=True)
def rows_differ(a, b, out):  # out[i] = (a[i] != b[i]).any(), as numpy compares (NaN differs)
    for i in range(a.shape[0]):
        differs = False
        for j in range(a.shape[1]):
            if a[i, j] != b[i, j]:
                differs = True
                break
        out[i] = differs


@njit(cache=True, nogil=True)
def take_rows(src, index, out):  # out[i] = src[index[i]]
    for i in range(index.shape[0]):
        r = index[i]
        for j in range(src.shape[1]):
            out[i, j] = src[r, j]


@njit(cache=True, nogil=True)
def put_rows(dst, index, src):  # dst[index[i]] = src[i]
    for i in range(index.shape[0]):
        r = index[i]
        for j in range(src.shape[1]):
            dst[r, j] = src[i, j]
