"""The metallic-roughness model's relit 8-bit colour in one compiled pass per row
(``MetallicRoughnessModel.srgb8_rows``).

The same arithmetic in the same order as ``MetallicRoughnessModel.evaluate``
followed by ``shading.radiance`` and ``shading.srgb8`` (float64 BRDF, float32
tone curve), fused: no (N, 3) temporaries, and the GIL is released. Texture
sets and glTF assets are this model, so it is what their texture passes shade.
Imported on first use: a process that never shades pays no compile or cache load.
"""

from __future__ import annotations

import math

from numba import njit

from appedit_builtins.brdf._shading_jit import half_vector, srgb_byte

PI = math.pi
DIELECTRIC_F0 = 0.04
MIN_ALPHA = 1e-3


@njit(cache=True, nogil=True)
def metallic_roughness_srgb8(params, wi, wo, intensity, exposure, out):
    for i in range(params.shape[0]):  # out[i] = srgb8(radiance(i))
        ix, iy, iz = wi[i, 0], wi[i, 1], wi[i, 2]
        ox, oy, oz = wo[i, 0], wo[i, 1], wo[i, 2]
        if not (iz > 0.0 and oz > 0.0):  # below the surface: black
            out[i, 0] = out[i, 1] = out[i, 2] = 0
            continue
        hx, hy, hz = half_vector(ix, iy, iz, ox, oy, oz)
        metal = params[i, 3]
        alpha = max(params[i, 4] ** 2, MIN_ALPHA)
        a2 = alpha * alpha
        ci, co = min(iz, 1.0), min(oz, 1.0)
        c2 = min(max(hz, 0.0), 1.0) ** 2
        ggx = a2 / (PI * (c2 * (a2 - 1.0) + 1.0) ** 2)
        gv = ci * math.sqrt(co * co * (1.0 - a2) + a2)
        gl = co * math.sqrt(ci * ci * (1.0 - a2) + a2)
        spec = ggx * (0.5 / max(gv + gl, 1e-12))
        cos_d = ix * hx + iy * hy + iz * hz
        wi5 = (1.0 - ci) ** 5
        wo5 = (1.0 - co) ** 5
        wd5 = (1.0 - min(max(cos_d, 0.0), 1.0)) ** 5
        light = iz * intensity
        for c in range(3):
            base = params[i, c]
            f0 = DIELECTRIC_F0 + (base - DIELECTRIC_F0) * metal
            diffuse = ((1.0 - (f0 + (1.0 - f0) * wi5)) * (1.0 - (f0 + (1.0 - f0) * wo5))
                       * (base * (1.0 - metal)) / PI)
            rho = diffuse + (f0 + (1.0 - f0) * wd5) * spec
            out[i, c] = srgb_byte(rho * light, exposure)
