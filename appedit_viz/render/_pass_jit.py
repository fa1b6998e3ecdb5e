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
