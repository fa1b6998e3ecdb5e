"""The Cook-Torrance model's relit 8-bit colour in one compiled pass per row
(``CookTorranceModel.srgb8_rows``).

The same arithmetic in the same order as ``CookTorranceModel.evaluate``
followed by ``shading.radiance`` and ``shading.srgb8`` (float64 BRDF, float32
tone curve), fused: no (N, 3) temporaries, and the GIL is released. Texture
sets with a colour and a roughness map but no metalness read as this model.
Imported on first use: a process that never shades pays no compile or cache load.
"""

from __future__ import annotations

import math

from numba import njit

from appedit_builtins.brdf._shading_jit import half_vector, srgb_byte

PI = math.pi


@njit(cache=True, nogil=True)
def cook_torrance_srgb8(params, wi, wo, intensity, exposure, out):
    for i in range(params.shape[0]):  # out[i] = srgb8(radiance(i))
        ix, iy, iz = wi[i, 0], wi[i, 1], wi[i, 2]
        ox, oy, oz = wo[i, 0], wo[i, 1], wo[i, 2]
        if not (iz > 0.0 and oz > 0.0):  # below the surface: black
            out[i, 0] = out[i, 1] = out[i, 2] = 0
            continue
        hx, hy, hz = half_vector(ix, iy, iz, ox, oy, oz)
        m, f0 = params[i, 6], params[i, 7]
        c2 = min(max(hz, 1e-6), 1.0) ** 2
        tan2 = (1.0 - c2) / c2
        d = math.exp(-tan2 / m ** 2) / (PI * m ** 2 * c2 * c2)
        cos_d = ix * hx + iy * hy + iz * hz
        k = 2.0 * hz / max(cos_d, 1e-12)
        g = min(1.0, min(k * oz, k * iz))
        fresnel = f0 + (1.0 - f0) * (1.0 - min(max(cos_d, 0.0), 1.0)) ** 5
        spec = d * g * fresnel / (4.0 * max(iz * oz, 1e-12))
        light = iz * intensity
        for c in range(3):
            rho = params[i, c] / PI + params[i, 3 + c] * spec
            out[i, c] = srgb_byte(rho * light, exposure)
