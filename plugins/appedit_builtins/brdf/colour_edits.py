"""Edit operations in user terms, shared by the BRDF plugins.

Colour operations act on any group of three RGB albedo parameters (names
ending ``_r _g _b``, e.g. ``kd``, ``ks``) and work in Oklab (colour-science),
a perceptual space where hue is an angle and chroma a radius; parameters are
linear sRGB in and out.

| operation  | on            | value            | propagated as            |
|------------|---------------|------------------|--------------------------|
| hue        | RGB group     | degrees          | linear: h + e            |
| chroma     | RGB group     | factor > 0       | log: C * exp(e)          |
| lightness  | RGB group     | factor > 0       | log: L * exp(e) (Oklab L) |
| specular   | ks columns    | factor > 0       | log: ks * exp(e)         |
| glossiness | lobe width    | factor > 0       | log: width / exp(e)      |

Each propagates as e = sum_c g_c u_c with g = encode(value) (core/edits.py).
Results stay in the parameters' range without clipping a colour's hue: a
colour pushed out of range loses chroma (bisection at fixed L and hue) and
then lightness, instead of being clipped channel by channel. Rows with e = 0
are not touched, so a zero edit is bit-exactly the identity.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from appedit_viz.core.brdf import BRDFModel, ParamSpec
from appedit_viz.core.edits import Operation

BISECTION_STEPS = 24  # chroma found to 6e-8 of its value


@lru_cache(maxsize=1)
def matrices() -> dict[str, np.ndarray]:
    """colour-science's sRGB and Oklab matrices, composed once.

    Imported on first use: colour-science is slow to import, which every
    model module would otherwise pay. The maths is done here rather than by
    colour.XYZ_to_Oklab, whose per-call overhead exceeds the arithmetic.
    """
    from colour.models import RGB_COLOURSPACES
    from colour.models.oklab import MATRIX_1_XYZ_TO_LMS, MATRIX_2_LMS_TO_LAB

    rgb_to_xyz = np.asarray(RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ, dtype=np.float64)
    rgb_to_lms = np.asarray(MATRIX_1_XYZ_TO_LMS, dtype=np.float64) @ rgb_to_xyz
    lms_to_lab = np.asarray(MATRIX_2_LMS_TO_LAB, dtype=np.float64)
    return {  # exact inverses: round trips are lossless
        "rgb_to_lms": rgb_to_lms, "lms_to_rgb": np.linalg.inv(rgb_to_lms),
        "lms_to_lab": lms_to_lab, "lab_to_lms": np.linalg.inv(lms_to_lab),
    }


def rgb_to_oklab(rgb: np.ndarray) -> np.ndarray:
    """Linear sRGB (M, 3) -> Oklab (as colour.XYZ_to_Oklab of the sRGB XYZ)."""
    return _rgb_to_lab_t(np.ascontiguousarray(np.asarray(rgb, np.float64).T)).T


def oklab_to_rgb(lab: np.ndarray) -> np.ndarray:
    return _lab_to_rgb_t(np.ascontiguousarray(np.asarray(lab, np.float64).T)).T


# The work is done on (3, M) arrays: 3 x 3 @ 3 x M is ~40x faster than M x 3 @ 3 x 3.
def _rgb_to_lab_t(rgb_t: np.ndarray) -> np.ndarray:
    m = matrices()
    return m["lms_to_lab"] @ np.cbrt(m["rgb_to_lms"] @ rgb_t)


def _lab_to_rgb_t(lab_t: np.ndarray) -> np.ndarray:
    m = matrices()
    lms = m["lab_to_lms"] @ lab_t
    return m["lms_to_rgb"] @ (lms * lms * lms)  # x * x * x: far faster than x ** 3


def rgb_parameters(name: str, group: str, low: float, high: float, default: float,
                   label: str) -> tuple[ParamSpec, ...]:
    """``name_r``, ``name_g``, ``name_b``: one RGB albedo group, as the colour
    operations find it (described as ``label red`` etc.)."""
    return tuple(ParamSpec(f"{name}_{c}", group, low, high, default, "albedo", f"{label} {colour}")
                 for c, colour in zip("rgb", ("red", "green", "blue"), strict=True))


def rgb_triples(model: BRDFModel, columns: tuple[int, ...]) -> list[tuple[int, int, int]]:
    """Positions (into ``columns``) of each addressed group of r, g, b parameters."""
    names = model.param_names
    pos = {c: k for k, c in enumerate(columns)}
    out = []
    for cols in model.groups.values():
        suffixes = tuple(names[c][-2:] for c in cols)
        if len(cols) == 3 and suffixes == ("_r", "_g", "_b") and all(c in pos for c in cols):
            out.append(tuple(pos[c] for c in cols))
    return out


def gamut_map(lab: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """RGB (M, 3) of ``lab`` (M, 3) pulled into [low, high] (3,) at fixed hue.

    Lightness is limited to the range of in-range greys, then the chroma is
    reduced by bisection until every channel fits.
    """
    lab_t = np.ascontiguousarray(lab.T)
    lab_t[0] = np.clip(lab_t[0], np.cbrt(np.max(low)), np.cbrt(np.min(high)))
    lo, hi = low[:, None], high[:, None]
    rgb_t = _lab_to_rgb_t(lab_t)
    bad = np.flatnonzero(np.any((rgb_t < lo) | (rgb_t > hi), axis=0))
    if bad.size:
        sub = lab_t[:, bad]
        lo_t, hi_t = np.zeros(bad.size), np.ones(bad.size)
        for _ in range(BISECTION_STEPS):
            t = 0.5 * (lo_t + hi_t)
            trial = _lab_to_rgb_t(np.vstack([sub[:1], sub[1:] * t]))
            ok = np.all((trial >= lo) & (trial <= hi), axis=0)
            lo_t, hi_t = np.where(ok, t, lo_t), np.where(ok, hi_t, t)
        rgb_t[:, bad] = _lab_to_rgb_t(np.vstack([sub[:1], sub[1:] * lo_t]))
    return np.clip(rgb_t.T, low, high)


class ColourOperation(Operation):
    """Base of the Oklab edits: find RGB triples, change L/C/h where e != 0."""

    log_space = True

    def check(self, value):
        if self.log_space and not np.all(value > 0):
            return f"{self.name} factors must be positive"
        return None

    def encode(self, model, columns, value):
        return np.log(value) if self.log_space else value

    def accepts(self, model: BRDFModel, columns: tuple[int, ...]) -> str | None:
        """Why this operation cannot act on ``columns``, or None."""
        n = 3 * len(rgb_triples(model, columns))
        if n == 0 or n != len(columns):
            return f"'{self.name}' needs a group of r, g, b parameters (kd, ks, ...)"
        return None

    def apply(self, model, params, columns, e):
        lows, highs = model.lows, model.highs
        for triple in rgb_triples(model, columns):
            cols = [columns[k] for k in triple]
            amount = e[:, list(triple)].mean(axis=1)
            rows = np.flatnonzero(amount != 0)
            if rows.size == 0:
                continue
            lab = rgb_to_oklab(params[np.ix_(rows, cols)])
            lab = self.change(lab, amount[rows])
            params[np.ix_(rows, cols)] = gamut_map(lab, lows[cols], highs[cols])

    def change(self, lab: np.ndarray, amount: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class Hue(ColourOperation):
    """Rotate the hue angle by e degrees (chroma and lightness kept)."""

    name = "hue"
    log_space = False

    def change(self, lab, amount):
        t = np.deg2rad(amount)
        c, s = np.cos(t), np.sin(t)
        a, b = lab[:, 1].copy(), lab[:, 2].copy()
        lab[:, 1], lab[:, 2] = c * a - s * b, s * a + c * b
        return lab


class Chroma(ColourOperation):
    """Scale the Oklab chroma (saturation) by exp(e)."""

    name = "chroma"

    def change(self, lab, amount):
        lab[:, 1:] *= np.exp(amount)[:, None]
        return lab


class Lightness(ColourOperation):
    """Scale the Oklab lightness by exp(e); hue and chroma kept."""

    name = "lightness"

    def change(self, lab, amount):
        lab[:, 0] *= np.exp(amount)
        return lab


class Specular(Operation):
    """Scale specular albedo by exp(e), capped so the colour of ks is kept."""

    name = "specular"

    def check(self, value):
        return None if np.all(value > 0) else "specular factors must be positive"

    def encode(self, model, columns, value):
        return np.log(value)

    def accepts(self, model, columns):
        names = model.param_names
        if not all(names[c].startswith("ks") for c in columns):
            return "'specular' scales specular albedo parameters (ks ...)"
        return None

    def apply(self, model, params, columns, e):
        cols = list(columns)
        values = params[:, cols]
        factor = np.exp(e)
        room = model.highs[cols] / np.maximum(values * factor, 1e-300)
        factor = factor * np.minimum(1.0, room.min(axis=1, keepdims=True))
        params[:, cols] = np.where(e != 0, values * factor, values)


class PowerGlossiness(Operation):
    """Sharpen (> 1) or widen (< 1) a lobe: width parameter * exp(e) ** power."""

    name = "glossiness"

    def __init__(self, group: str, power: float):
        self.group = group
        self.power = power

    def check(self, value):
        return None if np.all(value > 0) else "glossiness factors must be positive"

    def encode(self, model, columns, value):
        return np.log(value)

    def accepts(self, model, columns):
        width = model.groups.get(self.group, ())
        if not all(c in width for c in columns):
            return f"'glossiness' applies to the lobe width '{self.group}'"
        return None

    def apply(self, model, params, columns, e):
        cols = list(columns)
        width = params[:, cols]
        params[:, cols] = np.where(e != 0, width * np.exp(self.power * e), width)


def glossiness_by_power(group: str, power: float) -> PowerGlossiness:
    """Glossiness for a lobe whose angular width goes as ``param ** (-1 / power)``."""
    return PowerGlossiness(group, power)


def albedo_operations() -> tuple[Operation, ...]:
    """The colour and specular operations every model with RGB albedos offers."""
    return (Hue(), Chroma(), Lightness(), Specular())
