"""Radial subsurface-scattering profiles per position, after Peers et al. (2006).

| parameter          | group   | range  | default          | unit                         |
|--------------------|---------|--------|------------------|------------------------------|
| tint_r/g/b         | tint    | [0, 1] | 0.9, 0.8, 0.7    | colour of the scattered light |
| p00_00 .. p19_19   | profile | [0, 1] | exponential, 0.6 | fraction of incident power   |

The profile of a position is a 20 x 20 polar grid around it: ``pRR_AA`` is
the fraction of the power entering at the position that leaves the surface
at a distance in ring RR, [RR, RR + 1) * R_MAX / 20, and in azimuth sector
AA, [AA, AA + 1) * 2 pi / 20 of the local tangent frame. The azimuth axis
keeps the anisotropy of heterogeneous or layered materials (Peers et al.
store full 2-D scattering footprints); an isotropic material has equal
sectors. A = sum of the profile is the total diffuse reflectance; it is
physically valid when A <= 1. Channel c leaves tint_c times that.

The viewer cannot shade subsurface transport (``interactive = False``), but
propagation needs appearance features, so ``evaluate`` returns a reciprocal
pseudo-BRDF that sees both the total and the shape of the profile:

rho_c(wi, wo) = tint_c * ((1 - BETA) A / pi + BETA D(u) / 4),

where u = (wi_xy - wo_xy) / 2 lies in the unit disk and D is the profile
read as a density over that disk (ring <- |u|, sector <- angle of u, the
mass of each bin divided by its area, averaged with the opposite sector so
that swapping wi and wo, u -> -u, gives the same value). The offset between
the directions' projections stands in for the offset between entry and
exit points: a tight profile is bright near wi = wo, a broad one far from
it. Because the projected-solid-angle measure is area on the unit disk, the
directional albedo is <= tint * A, so A <= 1 keeps it <= 1.

Edits: ``blur`` (a Gaussian of the given width in bins over rings and
sectors, mass-conserving, width propagated linearly), the colour operations
on ``tint``, and scale/offset of the profile or single bins (core).
"""

from __future__ import annotations

import numpy as np

from appedit_builtins.brdf.colour_edits import albedo_operations
from appedit_viz.core.brdf import BRDFModel, ParamSpec
from appedit_viz.core.edits import Operation

N_R, N_A = 20, 20
R_MAX_MM = 10.0  # physical radius of the outer ring (documentation and demos)
BETA = 0.5  # weight of the profile shape in the pseudo-BRDF
P0 = 3  # first profile column
BLUR_CHUNK = 4096
# area of the bins of ring i of the unit disk: (1/2) (2 pi / N_A) (r_{i+1}^2 - r_i^2)
RING_BIN_AREA = np.pi / N_A * (2 * np.arange(N_R) + 1) / N_R**2


def exponential_profile(total: float, length: float, anisotropy: float = 0.0,
                        direction: float = 0.0) -> np.ndarray:
    """(N_R * N_A,) masses of e^(-r / length) (r in units of R_MAX), summing to total.

    ``anisotropy`` in [0, 1) modulates the sectors by 1 + a cos(phi - direction).
    """
    r = (np.arange(N_R) + 0.5) / N_R
    ring = r * np.exp(-r / length)  # 2-D: mass of a ring grows with its radius
    phi = (np.arange(N_A) + 0.5) / N_A * 2 * np.pi
    sector = 1.0 + anisotropy * np.cos(phi - direction)
    grid = np.outer(ring, sector)
    return (total * grid / grid.sum()).ravel()


DEFAULT_PROFILE = exponential_profile(0.6, 0.15)


def _parameters() -> tuple[ParamSpec, ...]:
    tint = [ParamSpec(f"tint_{c}", "tint", 0.0, 1.0, v, "albedo", f"scattering colour {c}")
            for c, v in zip("rgb", (0.9, 0.8, 0.7), strict=True)]
    prof = [
        ParamSpec(f"p{i:02d}_{j:02d}", "profile", 0.0, 1.0, float(DEFAULT_PROFILE[i * N_A + j]),
                  "fraction", f"ring {i}, sector {j}")
        for i in range(N_R) for j in range(N_A)
    ]
    return tuple(tint + prof)


PARAMETERS = _parameters()


def _bins(wi: np.ndarray, wo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ring and sector (folded to [0, N_A/2)) of u = (wi_xy - wo_xy) / 2, symmetric in swap."""
    u = 0.5 * (wi[..., :2] - wo[..., :2])
    flip = (u[..., 1] < 0) | ((u[..., 1] == 0) & (u[..., 0] < 0))
    u = np.where(flip[..., None], -u, u)
    ring = np.minimum((np.hypot(u[..., 0], u[..., 1]) * N_R).astype(np.int64), N_R - 1)
    phi = np.arctan2(u[..., 1], u[..., 0])  # in [0, pi]
    sector = np.minimum((phi / (2 * np.pi) * N_A).astype(np.int64), N_A // 2 - 1)
    return ring, sector


def gaussian_kernels(width: np.ndarray, n: int, circular: bool) -> np.ndarray:
    """(M, n, n) column-normalised Gaussian blur matrices: K[target, source]."""
    idx = np.arange(n)
    diff = idx[:, None] - idx[None, :]
    if circular:
        diff = (diff + n // 2) % n - n // 2
    k = np.exp(-0.5 * (diff[None] / np.maximum(width, 1e-9)[:, None, None]) ** 2)
    return k / k.sum(axis=1, keepdims=True)


class Blur(Operation):
    """Blur the whole profile with a Gaussian of width e bins; keeps A and the range."""

    name = "blur"

    def check(self, value):
        return None if np.all(value >= 0) else "blur widths must be >= 0 (in bins)"

    def accepts(self, model, columns):
        if tuple(columns) != tuple(range(P0, P0 + N_R * N_A)):
            return "'blur' applies to the whole 'profile'"
        return None

    def apply(self, model, params, columns, e):
        width = e.mean(axis=1)
        rows = np.flatnonzero(width > 0)
        for s in range(0, rows.size, BLUR_CHUNK):
            r = rows[s : s + BLUR_CHUNK]
            grid = params[r, P0 : P0 + N_R * N_A].reshape(-1, N_R, N_A)
            kr = gaussian_kernels(width[r], N_R, circular=False)
            ka = gaussian_kernels(width[r], N_A, circular=True)
            out = kr @ grid @ ka.transpose(0, 2, 1)
            params[r, P0 : P0 + N_R * N_A] = np.clip(out.reshape(len(r), -1), 0.0, 1.0)


class RadialProfileModel(BRDFModel):
    name = "radial_profile"
    description = "per-position 20 x 20 polar subsurface profiles (Peers et al. 2006)"
    interactive = False

    def parameters(self):
        return PARAMETERS

    def evaluate(self, params, wi, wo):
        params = np.asarray(params, dtype=np.float64)
        wi, wo = np.broadcast_arrays(np.asarray(wi, float), np.asarray(wo, float))
        above = (wi[..., 2] > 0) & (wo[..., 2] > 0)
        prof = params[:, P0 : P0 + N_R * N_A]
        ring, sector = _bins(wi, wo)
        shape = np.broadcast_shapes((len(params), 1), ring.shape)
        a = np.broadcast_to(ring * N_A + sector, shape)
        b = np.broadcast_to(ring * N_A + sector + N_A // 2, shape)
        density = 0.5 * (np.take_along_axis(prof, a, 1) + np.take_along_axis(prof, b, 1))
        density = density / RING_BIN_AREA[np.broadcast_to(ring, shape)]
        total = prof.sum(axis=1)[:, None]
        grey = (1 - BETA) * total / np.pi + BETA * density / 4.0
        rho = params[:, None, 0:3] * grey[..., None]
        return np.where(above[..., None], rho, 0.0)

    def edit_operations(self):
        return (Blur(), *albedo_operations())

    @staticmethod
    def total(params: np.ndarray) -> np.ndarray:
        """Total diffuse reflectance A of each sample's profile."""
        return np.asarray(params)[:, P0 : P0 + N_R * N_A].sum(axis=1)

    @classmethod
    def sample_valid(cls, rng: np.random.Generator, n: int) -> np.ndarray:
        """Random tints and noisy exponential profiles with A <= 1."""
        out = np.empty((n, P0 + N_R * N_A))
        out[:, :P0] = rng.uniform(0.0, 1.0, (n, 3))
        for k in range(n):
            prof = exponential_profile(1.0, rng.uniform(0.03, 0.6), rng.uniform(0, 0.9),
                                       rng.uniform(0, 2 * np.pi))
            prof *= rng.lognormal(0.0, 0.3, prof.size)
            out[k, P0:] = prof * rng.uniform(0.05, 1.0) / prof.sum()
        return out
