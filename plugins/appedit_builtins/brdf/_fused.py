"""Running a model's compiled ``srgb8`` kernel over rows (``srgb8_rows``).

The kernels release the GIL, so many rows are shaded in two halves at once, the
second in one helper thread (one per caller priority, ``helper_thread``): a texture
pass in a worker then takes both cores for the short time it runs, and the GUI
thread stays free.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from appedit_viz.core.threads import helper_thread

SPLIT_ROWS = 50_000  # shading more rows than this runs over two halves at once


def srgb8_rows(kernel: Callable, params, wi, wo, intensity: float,
               exposure: float) -> np.ndarray:
    """(N, 3) uint8 from ``kernel(params, wi, wo, intensity, exposure, out)`` over rows
    of local directions (N, 3), in two halves at once when there are many."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    wi = np.ascontiguousarray(wi, dtype=np.float64)
    wo = np.ascontiguousarray(wo, dtype=np.float64)
    out = np.empty((len(params), 3), dtype=np.uint8)
    exposed = np.float32(exposure)

    def rows(lo: int, hi: int) -> None:
        kernel(params[lo:hi], wi[lo:hi], wo[lo:hi], float(intensity), exposed, out[lo:hi])

    n = len(params)
    if n < SPLIT_ROWS or (os.cpu_count() or 1) < 2:
        rows(0, n)
        return out
    half = helper_thread("fused-shade").submit(rows, n // 2, n)
    try:
        rows(0, n // 2)
    finally:
        half.result()
    return out
