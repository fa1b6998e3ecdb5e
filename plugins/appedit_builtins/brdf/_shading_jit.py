"""What the models' compiled shading kernels share: the half vector of a row's
directions and the sRGB byte of one linear value.

Both are the arithmetic of their numpy counterparts in the same order
(``brdf.local_cosines``; ``shading.srgb8``: float32 exposure, clip to [0, 1], the
transfer curve, rounding to the nearest of 256 levels). Inlined into each kernel
that calls them (numba does not notice a change here in those kernels' caches:
clear ``__pycache__`` after editing this file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

F32 = np.float32
EXPOSURE_LOW = F32(0.0031308)  # where the sRGB curve turns from linear to the power
SLOPE = F32(12.92)
GAIN = F32(1.055)
OFFSET = F32(0.055)
GAMMA = F32(1 / 2.4)
LEVELS = F32(255)
ZERO = F32(0.0)
ONE = F32(1.0)


@njit(cache=True, nogil=True, inline="always")
def srgb_byte(linear, exposure):
    x = min(max(F32(linear) * exposure, ZERO), ONE)
    v = x * SLOPE if x <= EXPOSURE_LOW else GAIN * x ** GAMMA - OFFSET
    return np.uint8(np.rint(v * LEVELS))


@njit(cache=True, nogil=True, inline="always")
def half_vector(ix, iy, iz, ox, oy, oz):
    hx, hy, hz = ix + ox, iy + oy, iz + oz
    length = max(math.sqrt(hx * hx + hy * hy + hz * hz), 1e-12)
    return hx / length, hy / length, hz / length
