"""Selection geometry and combine modes (glue's subset modes), in pure numpy.

A lasso or box drawn in a 2-D projection becomes a boolean mask over the
samples; the mask combines with the current selection by mode. The modifier
convention is the usual one: Shift adds, Ctrl subtracts, Shift+Ctrl intersects.
"""

from __future__ import annotations

import numpy as np

MODES = ("replace", "add", "remove", "intersect")
ALIASES = {"subtract": "remove"}


def normalise_mode(mode: str) -> str:
    """The canonical mode name (``subtract`` is ``remove``); ValueError if unknown."""
    m = ALIASES.get(mode, mode)
    if m not in MODES:
        raise ValueError(f"unknown selection mode '{mode}' (known: {', '.join(MODES)}, subtract)")
    return m


def mode_for_modifiers(shift: bool, ctrl: bool) -> str:
    if shift and ctrl:
        return "intersect"
    if shift:
        return "add"
    return "remove" if ctrl else "replace"


def combine(current: np.ndarray, pick: np.ndarray, mode: str) -> np.ndarray:
    """The new selection mask from the current one and a picked mask."""
    cur = np.asarray(current, dtype=bool)
    new = np.asarray(pick, dtype=bool)
    m = normalise_mode(mode)
    if m == "replace":
        return new.copy()
    if m == "add":
        return cur | new
    if m == "remove":
        return cur & ~new
    return cur & new


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of ``points`` (N, 2) lie inside ``polygon`` (M, 2).

    Vectorised over points, looped over the M edges, so a hand-drawn lasso of a
    few hundred vertices stays fast on 250k points. The bounding box is tested
    first to skip most points.
    """
    pts = np.asarray(points, dtype=np.float64)
    poly = np.asarray(polygon, dtype=np.float64)
    inside = np.zeros(len(pts), dtype=bool)
    if len(poly) < 3 or not len(pts):
        return inside
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    cand = np.flatnonzero(((pts >= lo) & (pts <= hi)).all(axis=1))
    x, y = pts[cand, 0], pts[cand, 1]
    odd = np.zeros(len(cand), dtype=bool)
    xj, yj = poly[-1]
    for xi, yi in poly:
        crosses = (yi > y) != (yj > y)
        if crosses.any():
            with np.errstate(divide="ignore", invalid="ignore"):
                x_at = (xj - xi) * (y - yi) / (yj - yi) + xi
            odd ^= crosses & (x < x_at)
        xj, yj = xi, yi
    inside[cand] = odd
    return inside


def points_in_box(points: np.ndarray, corner_a, corner_b) -> np.ndarray:
    """Which points lie in the axis-aligned box spanned by two corners (inclusive)."""
    pts = np.asarray(points, dtype=np.float64)
    lo = np.minimum(corner_a, corner_b)
    hi = np.maximum(corner_a, corner_b)
    return ((pts >= lo) & (pts <= hi)).all(axis=1)


def nearest_point(points: np.ndarray, xy, max_distance: float) -> int | None:
    """Index of the point nearest ``xy`` within ``max_distance``, else None."""
    pts = np.asarray(points, dtype=np.float64)
    if not len(pts):
        return None
    d2 = ((pts - np.asarray(xy, dtype=np.float64)) ** 2).sum(axis=1)
    i = int(np.argmin(d2))
    return i if d2[i] <= max_distance**2 else None
