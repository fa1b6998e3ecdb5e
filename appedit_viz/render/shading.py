"""Relighting samples through their BRDF plugin, in numpy.

``colour_i = rho_i(wi, wo) * cos(theta_i) * intensity`` for one directional
light, then tone mapped (exposure, clip) to 8-bit sRGB. Directions go into
each sample's local frame (z = normal). ``Shader`` caches the last colours
and re-shades only the samples whose parameters changed, so an edit change
stays interactive on large data.

Each distinct appearance is shaded once: rows whose parameters *and* local
light and view directions are identical give identical colours, so the BRDF
is evaluated on the distinct rows only and the colours are scattered. This is
exact (per-texel normals and view directions still apply: rows that differ in
either are different rows); it pays where directions repeat (a texture set on
a plane under a distant or orthographic view, copies of 8-bit maps), and is
skipped when nearly every texel has its own directions (a close perspective
eye), where grouping would only cost.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.reduction import distinct_rows

GROUPING_MAX_FRACTION = 0.5  # group rows only if at most this fraction is distinct


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal (t, b, n) per row; any tangent will do for isotropic models."""
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t = np.cross(helper, n)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return t, np.cross(n, t), n


def to_local(frames: tuple[np.ndarray, np.ndarray, np.ndarray], w: np.ndarray) -> np.ndarray:
    """World directions (N, 3) or (3,) -> local (N, 3)."""
    t, b, n = frames
    w = np.broadcast_to(w, n.shape)
    return np.stack([np.einsum("ij,ij->i", w, a) for a in (t, b, n)], axis=1)


def radiance(model: BRDFModel, params: np.ndarray, wi: np.ndarray, wo: np.ndarray,
             intensity: float = 1.0) -> np.ndarray:
    """Linear RGB (N, 3) float32 for local light/view directions (N, 3)."""
    rho = model.evaluate(params, wi[:, None, :], wo[:, None, :])[:, 0, :]
    cos_i = np.clip(wi[:, 2], 0.0, None)
    return (rho * (cos_i * intensity)[:, None]).astype(np.float32)


def radiance_once(model: BRDFModel, params: np.ndarray, wi: np.ndarray, wo: np.ndarray,
                  intensity: float = 1.0, directions: np.ndarray | None = None,
                  exposure: float | None = None) -> tuple[np.ndarray, int]:
    """``radiance`` evaluated once per distinct (parameters, wi, wo) row, and the
    number of rows evaluated. ``directions``: a label per row with equal labels for
    equal (wi, wo) (or None: group by the directions themselves). ``exposure``:
    the rows' sRGB bytes instead (``radiance_srgb8``)."""
    def shade(p: np.ndarray, i: np.ndarray, o: np.ndarray) -> np.ndarray:
        if exposure is None:
            return radiance(model, p, i, o, intensity)
        return radiance_srgb8(model, p, i, o, intensity, exposure)

    params = np.ascontiguousarray(params, dtype=np.float64)
    n = len(params)
    if directions is None:
        key = np.hstack([params, wi, wo])
    else:
        key = np.hstack([params, directions[:, None].astype(np.float64)])
    groups = distinct_rows(key)
    if groups.n_rows > GROUPING_MAX_FRACTION * n:
        return shade(params, wi, wo), n
    first = groups.first
    return shade(params[first], wi[first], wo[first])[groups.row_of], groups.n_rows


def radiance_srgb8(model: BRDFModel, params: np.ndarray, wi: np.ndarray, wo: np.ndarray,
                   intensity: float = 1.0, exposure: float = 1.0) -> np.ndarray:
    """``srgb8(radiance(...))``, through the model's fused ``srgb8_rows`` if it has one
    (a compiled pass without temporaries that releases the GIL), else in numpy."""
    fused = getattr(model, "srgb8_rows", None)
    if fused is not None:
        return fused(params, wi, wo, intensity, exposure)
    return srgb8(radiance(model, params, wi, wo, intensity), exposure)


def prepare_shading(model: BRDFModel) -> bool:
    """Load the model's fused shading pass now (True if it has one) by shading one row.

    A compiled pass is loaded from numba's cache on its first call, which holds the
    interpreter for a fraction of a second (seconds when it must compile): call this
    in the worker that reads a file, so the window's first shading does not pay it.
    """
    if getattr(model, "srgb8_rows", None) is None:
        return False
    up = np.array([[0.0, 0.0, 1.0]])
    radiance_srgb8(model, np.asarray(model.defaults, dtype=np.float64)[None, :], up, up)
    return True


def srgb8(linear: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """Clip to [0, 1] after exposure, apply the sRGB transfer curve, quantise."""
    x = np.clip(np.asarray(linear, dtype=np.float32) * np.float32(exposure), 0.0, 1.0)
    low = x * np.float32(12.92)
    high = np.float32(1.055) * np.power(x, np.float32(1 / 2.4)) - np.float32(0.055)
    return np.rint(np.where(x <= 0.0031308, low, high) * 255).astype(np.uint8)


def overlay(rgb: np.ndarray, labels: np.ndarray, colours: np.ndarray,
            opacity: float = 0.45) -> np.ndarray:
    """Blend constraint colours (C, 3 in [0, 1]) over samples with label >= 0."""
    out = rgb.copy()
    painted = labels >= 0
    if painted.any() and len(colours):
        tint = np.asarray(colours, dtype=np.float32)[labels[painted]] * 255
        mixed = (1 - opacity) * rgb[painted].astype(np.float32) + opacity * tint
        out[painted] = np.rint(mixed).astype(np.uint8)
    return out


class Shader:
    """Colours of a fixed set of samples under a movable light and eye."""

    def __init__(self, model: BRDFModel, positions: np.ndarray, normals: np.ndarray,
                 intensity: float = 3.0, exposure: float = 1.0, group: bool = True):
        self.model = model
        # False: rows are known to be distinct appearances (texel units), so grouping
        # them again would only cost a sort
        self.group = group
        self.positions = np.asarray(positions, dtype=np.float64)
        self.frames = tangent_frames(np.asarray(normals, dtype=np.float64))
        self.intensity = float(intensity)
        self.exposure = float(exposure)
        self.light: np.ndarray | None = None  # unit direction towards the light
        self.eye: np.ndarray | None = None  # camera position
        self._wi = self._wo = None
        self._params: np.ndarray | None = None
        self._rgb: np.ndarray | None = None
        self.last_shaded = 0  # how many samples the last call re-shaded
        self.last_evaluated = 0  # how many BRDF evaluations that took (distinct rows)
        self._directions: np.ndarray | None = None  # label per equal (wi, wo), or None
        self._directions_known = False

    def set_light(self, direction: np.ndarray) -> None:
        d = np.asarray(direction, dtype=np.float64)
        self.light = d / np.linalg.norm(d)
        self._wi = to_local(self.frames, self.light)
        self._rgb = None
        self._directions_known = False

    def set_eye(self, eye: np.ndarray) -> None:
        """Per-sample view directions towards the camera position."""
        self.eye = np.array(eye, dtype=np.float64)
        v = self.eye[None, :] - self.positions
        v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
        self._wo = to_local(self.frames, v)
        self._rgb = None
        self._directions_known = False

    def _direction_labels(self) -> np.ndarray | None:
        """Equal labels for rows with equal (wi, wo); None if nearly all differ (or the
        rows are not grouped)."""
        if not self.group:
            return None
        if not self._directions_known:
            groups = distinct_rows(np.hstack([self._wi, self._wo]))
            few = groups.n_rows <= GROUPING_MAX_FRACTION * len(self._wi)
            self._directions = groups.row_of if few else None
            self._directions_known = True
        return self._directions

    def _shade(self, params: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """sRGB colours of ``rows`` (all if None), once per distinct appearance."""
        return self._srgb_rows(params if rows is None else params[rows], rows)

    def _srgb_rows(self, p: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """sRGB colours of ``rows`` (all if None) whose parameters are ``p``, once per
        distinct appearance, through ``radiance_srgb8`` on every path (so a texture's
        pass and any other shading of the same rows give the same bytes)."""
        labels = self._direction_labels()
        wi, wo = (self._wi, self._wo) if rows is None else (self._wi[rows], self._wo[rows])
        if labels is None:
            self.last_evaluated = len(p)
            return radiance_srgb8(self.model, p, wi, wo, self.intensity, self.exposure)
        rgb, self.last_evaluated = radiance_once(
            self.model, p, wi, wo, self.intensity, labels if rows is None else labels[rows],
            self.exposure)
        return rgb

    def colours(self, params: np.ndarray, candidates: np.ndarray | None = None,
                columns: np.ndarray | None = None) -> np.ndarray:
        """sRGB uint8 (N, 3); only rows that differ from the previous call are shaded.

        ``candidates`` (indices) limits the comparison to rows that may have
        changed, and ``columns`` to parameter columns that may have: rows
        outside the one and columns outside the other must be unchanged since
        the previous call. Measured materials carry many parameters per sample
        (curves) while an edit touches a few, so the columns bound the work.
        """
        if self._wi is None or self._wo is None:
            raise RuntimeError("set_light and set_eye before shading")
        if self._params is None or self._params.shape != params.shape:
            # row-major as the data: a full re-shade (light, camera) reads whole rows,
            # which a column-major copy would make far slower than it makes edits faster
            self._params = np.array(params, copy=True)
            self._rgb, columns = None, np.empty(0, dtype=np.int64)  # nothing left to keep
        if self._rgb is None:  # new data, light or eye: every row, keeping only the
            rows = np.arange(len(params))  # columns that may have changed
            self._rgb = np.empty((len(params), 3), dtype=np.uint8)
        else:
            rows = self._changed_rows(params, candidates, columns)
        if rows.size > len(params) // 2:  # most rows: shade all, no fancy-index copies
            self._keep(params, None, columns)
            self._rgb[:] = self._shade(params, None)
        elif rows.size:
            self._keep(params, rows, columns)
            self._rgb[rows] = self._shade(params, rows)
        else:
            self.last_evaluated = 0
        self.last_shaded = int(rows.size)
        return self._rgb

    @property
    def rgb(self) -> np.ndarray | None:
        """The colours of the last call (rewritten in place by the next), or None."""
        return self._rgb

    def row_shading(self) -> RowShading:
        """What shading rows takes under the current light and eye, captured now (the
        direction arrays are replaced, never written, when either moves): a worker
        shades from it while this shader moves on."""
        if self._wi is None or self._wo is None:
            raise RuntimeError("set_light and set_eye before shading")
        return RowShading(self.model, self._wi, self._wo, self.intensity, self.exposure)

    def store_rows(self, rows: np.ndarray, params_rows: np.ndarray, rgb: np.ndarray) -> None:
        """Keep colours ``rgb`` shaded elsewhere (``row_shading``) from ``params_rows``
        for ``rows``, as ``update_rows`` would have."""
        self._params[rows] = params_rows
        self._rgb[rows] = rgb

    def store_all(self, params: np.ndarray, rgb: np.ndarray) -> None:
        """Keep colours ``rgb`` of every row shaded elsewhere (``row_shading``) from
        ``params``, as a full ``colours`` call would have. Both are kept, not copied:
        the caller hands them over."""
        self._params = np.asarray(params, dtype=np.float64)  # the caller's to give away
        self._rgb = np.asarray(rgb, dtype=np.uint8)

    def gathered(self, rows: np.ndarray) -> Shader:
        """A shader of this one's ``rows`` (repeats allowed) in the same light and eye,
        with their kept parameters and colours: every per-row array is a gather, so
        nothing is shaded or recomputed until parameters differ."""
        child = copy.copy(self)
        child.positions = np.take(self.positions, rows, axis=0)
        child.frames = tuple(np.take(f, rows, axis=0) for f in self.frames)
        for name in ("_wi", "_wo", "_params", "_rgb", "_directions"):
            kept = getattr(self, name)  # direction labels need only stay equal where equal
            setattr(child, name, None if kept is None else np.take(kept, rows, axis=0))
        return child

    def shaded_for(self, n_rows: int) -> bool:
        """True if colours of ``n_rows`` rows are kept under the current light and eye,
        so that ``update_rows`` may refresh some of them."""
        return (self._rgb is not None and self._params is not None
                and len(self._params) == n_rows)

    def update_rows(self, rows: np.ndarray, params_rows: np.ndarray,
                    columns: np.ndarray | None = None) -> np.ndarray:
        """Re-shade those of ``rows`` whose parameters (``params_rows``, one row each)
        differ from the kept ones, in ``rgb``; returns them. ``columns`` as in
        ``colours``. Needs ``shaded_for``: a bounded piece of a ``colours`` call, so
        a large change can be spread over several."""
        rows = np.asarray(rows, dtype=np.int64)
        kept = self._params[rows]
        if columns is None:
            differs = (params_rows != kept).any(axis=1)
        else:
            differs = np.zeros(len(rows), dtype=bool)
            for run in column_runs(columns):
                differs |= (params_rows[:, run] != kept[:, run]).any(axis=1)
        changed = rows[differs]
        self.last_evaluated = 0
        if changed.size:
            p = np.ascontiguousarray(params_rows[differs], dtype=np.float64)
            self._params[changed] = p
            self._rgb[changed] = self._srgb_rows(p, changed)
        self.last_shaded = int(changed.size)
        return changed

    def _changed_rows(self, params: np.ndarray, candidates: np.ndarray | None,
                      columns: np.ndarray | None) -> np.ndarray:
        """Rows whose parameters differ from the kept ones, looking only where they may."""
        every_row = candidates is None or len(candidates) == len(params)
        if columns is None:
            if every_row:
                return np.flatnonzero((params != self._params).any(axis=1))
            return candidates[(params[candidates] != self._params[candidates]).any(axis=1)]
        rows = slice(None) if every_row else candidates
        changed = np.zeros(len(params) if every_row else len(candidates), dtype=bool)
        for run in column_runs(columns):  # slices: views, not column gathers
            changed |= (params[rows, run] != self._params[rows, run]).any(axis=1)
        return np.flatnonzero(changed) if every_row else candidates[changed]

    def _keep(self, params: np.ndarray, rows: np.ndarray | None,
              columns: np.ndarray | None) -> None:
        """Remember ``params`` for the next comparison (only ``rows``/``columns`` if given)."""
        if columns is None:
            if rows is None:
                self._params[:] = params
            else:
                self._params[rows] = params[rows]
            return
        for run in column_runs(columns):
            if rows is None:
                self._params[:, run] = params[:, run]
            else:
                self._params[rows, run] = params[rows, run]


@dataclass(frozen=True)
class RowShading:
    """A shader's light and view directions per row, for shading off its thread."""

    model: BRDFModel
    wi: np.ndarray
    wo: np.ndarray
    intensity: float
    exposure: float

    def srgb(self, rows: np.ndarray, params_rows: np.ndarray) -> np.ndarray:
        """sRGB uint8 of ``rows`` with parameters ``params_rows`` (every row evaluated)."""
        return radiance_srgb8(self.model, np.ascontiguousarray(params_rows, dtype=np.float64),
                              self.wi[rows], self.wo[rows], self.intensity, self.exposure)


def column_runs(columns: np.ndarray) -> list[slice]:
    """Sorted unique column indices as slices of consecutive columns."""
    cols = np.unique(np.asarray(columns, dtype=np.int64))
    if cols.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(cols) != 1) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [cols.size]])
    return [slice(int(cols[a]), int(cols[b - 1]) + 1) for a, b in zip(starts, ends, strict=True)]
