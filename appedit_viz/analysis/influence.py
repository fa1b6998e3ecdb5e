"""What the influence view and the colour-by options show, as numbers and colours.

Single mode shows one constraint's influence function u_c (paper Sec. 5.2)
through a perceptually uniform colour map between editable limits. All mode
colours each sample by the constraint with the largest influence there,
darkened where that influence is small, so the reach of every stroke shows at
once. Colour maps come from matplotlib's tables (data only; no plotting).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

COLORMAPS = ("viridis", "magma", "cividis", "inferno", "plasma")
UNREACHED = np.array([60, 60, 64], dtype=np.uint8)  # samples no constraint reaches


@lru_cache(maxsize=16)
def colormap_lut(name: str, n: int = 256) -> np.ndarray:
    """(n, 3) uint8 table of a named perceptually uniform map."""
    if name not in COLORMAPS:
        raise ValueError(f"unknown colour map '{name}' (known: {', '.join(COLORMAPS)})")
    from matplotlib import colormaps

    rgba = colormaps[name](np.linspace(0.0, 1.0, n))
    lut = np.rint(rgba[:, :3] * 255).astype(np.uint8)
    lut.setflags(write=False)
    return lut


def normalise(values: np.ndarray, vmin: float, vmax: float) -> np.ndarray:
    """Values mapped to [0, 1] between the limits (clipped); ValueError if vmax <= vmin."""
    if not vmax > vmin:
        raise ValueError(f"colour limits need vmax > vmin, got [{vmin}, {vmax}]")
    return np.clip((np.asarray(values, dtype=np.float64) - vmin) / (vmax - vmin), 0.0, 1.0)


def map_scalars(values: np.ndarray, vmin: float, vmax: float, cmap: str) -> np.ndarray:
    """(N,) scalars -> (N, 3) uint8 through colour map ``cmap``: ``normalise``, then the
    nearest of the table's entries. The steps work in place on one float64 copy and the
    table is read as one 4-byte word per value (a 3-byte row gather is several times
    slower): a preview of the influence view maps every node on the GUI thread."""
    if not vmax > vmin:
        raise ValueError(f"colour limits need vmax > vmin, got [{vmin}, {vmax}]")
    words = _lut_words(cmap)
    t = np.asarray(values, dtype=np.float64) - vmin  # a new array: the steps below own it
    t /= vmax - vmin
    np.clip(t, 0.0, 1.0, out=t)
    t *= len(words) - 1
    np.rint(t, out=t)
    picked = np.take(words, t.astype(np.intp))
    return np.ascontiguousarray(picked.view(np.uint8).reshape(-1, 4)[:, :3])


@lru_cache(maxsize=16)
def _lut_words(name: str) -> np.ndarray:
    """``colormap_lut(name)`` as one little-endian RGBA word per entry (alpha 0)."""
    lut = colormap_lut(name)
    packed = np.zeros((len(lut), 4), dtype=np.uint8)
    packed[:, :3] = lut
    words = packed.view(np.uint32).ravel()
    words.setflags(write=False)
    return words


def dominant(influence: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: index of the constraint with the largest influence (-1 if none), and it."""
    u = np.asarray(influence, dtype=np.float64)
    if u.ndim != 2 or not u.shape[0]:
        n = u.shape[-1] if u.ndim else 0
        return np.full(n, -1, dtype=np.int64), np.zeros(n)
    arg = np.argmax(u, axis=0)
    best = u[arg, np.arange(u.shape[1])]
    arg = np.where(best > 0, arg, -1)
    return arg.astype(np.int64), best


def dominant_colours(influence: np.ndarray, colours: np.ndarray,
                     floor: float = 0.15) -> np.ndarray:
    """Constraint colour scaled by its influence (never below ``floor``); grey if unreached."""
    arg, best = dominant(influence)
    out = np.tile(UNREACHED, (len(arg), 1))
    hit = arg >= 0
    if hit.any():
        base = np.asarray(colours, dtype=np.float64)[arg[hit]] * 255
        k = (floor + (1 - floor) * best[hit])[:, None]
        out[hit] = np.rint(base * k).astype(np.uint8)
    return out


def influence_values(influence: np.ndarray | None, row: int, n: int) -> np.ndarray:
    """Row ``row`` of the (C, N) influence, zeros when there is none yet."""
    if influence is None or not 0 <= row < len(influence):
        return np.zeros(n)
    return np.asarray(influence[row], dtype=np.float64)


def categorical_colours(labels: np.ndarray, seed: int = 7) -> np.ndarray:
    """A stable distinct colour per integer label (components, frames); -1 is grey."""
    from matplotlib.colors import hsv_to_rgb

    lab = np.asarray(labels, dtype=np.int64)
    top = int(lab.max()) + 1 if lab.size and lab.max() >= 0 else 0
    hue = (np.arange(top) * 0.618034 + np.random.default_rng(seed).random()) % 1.0
    hsv = np.column_stack([hue, np.full(top, 0.65), np.full(top, 0.95)])
    table = np.rint(hsv_to_rgb(hsv) * 255).astype(np.uint8).reshape(-1, 3)
    out = np.tile(UNREACHED, (len(lab), 1))
    ok = lab >= 0
    out[ok] = table[lab[ok]]
    return out
