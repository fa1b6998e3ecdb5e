"""Ward's relit 8-bit colour in one compiled pass per row (``WardModel.srgb8_rows``).

The same arithmetic in the same order and precision as ``WardModel.evaluate``
followed by ``shading.radiance`` and ``shading.srgb8`` (float64 BRDF, float32
tone curve; exp and power are libm's, which numpy's vector ones match within an
ulp), fused: no (N, 3) temporaries, and the GIL is released, so a texture pass
in a worker leaves the GUI thread free. Imported on first use: a process
that never shades pays no compile or cache load.
"""

from __future__ import annotations

import math

from numba import njit

from appedit_builtins.brdf._shading_jit import half_vector, srgb_byte

PI = math.pi


@njit(cache=True, nogil=True)
def ward_srgb8(params, wi, wo, intensity, exposure, out):  # out[i] = srgb8(radiance(i))
    for i in range(params.shape[0]):
        ix, iy, iz = wi[i, 0], wi[i, 1], wi[i, 2]
        ox, oy, oz = wo[i, 0], wo[i, 1], wo[i, 2]
        if not (iz > 0.0 and oz > 0.0):  # below the surface: black
            out[i, 0] = out[i, 1] = out[i, 2] = 0
            continue
        hz = half_vector(ix, iy, iz, ox, oy, oz)[2]
        hz2 = min(max(hz * hz, 1e-12), 1.0)
        tan2 = (1.0 - hz2) / hz2
        a2 = params[i, 6] ** 2
        denom = 4.0 * PI * a2 * math.sqrt(max(iz * oz, 1e-12))
        lobe = math.exp(-tan2 / a2) / denom
        light = iz * intensity
        for c in range(3):
            rho = params[i, c] / PI + params[i, 3 + c] * lobe
            out[i, c] = srgb_byte(rho * light, exposure)
