"""Brush picking in numpy: every visible sample within a radius of the cursor.

Sample world positions are projected with the camera's composite matrix to
display pixels (VTK convention: origin bottom-left) and depth in [0, 1].
Visibility is a front-facing test plus, when a z-buffer is given, a depth
comparison, so the brush never paints through the object.
"""

from __future__ import annotations

import numpy as np


def project(points: np.ndarray, matrix: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(n, 3) world -> (n, 3) display x, y (pixels) and depth in [0, 1]."""
    w, h = size
    hom = np.column_stack([points, np.ones(len(points))]) @ np.asarray(matrix).T
    ndc = hom[:, :3] / np.where(np.abs(hom[:, 3:]) > 1e-300, hom[:, 3:], 1e-300)
    return np.column_stack([(ndc[:, 0] + 1) * 0.5 * w, (ndc[:, 1] + 1) * 0.5 * h,
                            (ndc[:, 2] + 1) * 0.5])


def front_facing(points: np.ndarray, normals: np.ndarray, eye: np.ndarray,
                 parallel_direction: np.ndarray | None = None) -> np.ndarray:
    """Samples whose normal points towards the camera."""
    if parallel_direction is not None:
        to_eye = -np.asarray(parallel_direction)[None, :]
    else:
        to_eye = np.asarray(eye)[None, :] - points
    return np.einsum("ij,ij->i", normals, to_eye) > 0


def brush_pick(display: np.ndarray, centre: tuple[float, float], radius: float,
               facing: np.ndarray | None = None, zbuffer: np.ndarray | None = None,
               depth_tolerance: float = 2e-3, pitch: float = 0.0) -> np.ndarray:
    """Indices (into ``display``) of visible samples within ``radius`` pixels of ``centre``.

    ``zbuffer`` is (h, w) with row 0 at the bottom, as VTK returns it. When
    samples are farther apart on screen than the brush (zoomed-in texels,
    ``pitch`` pixels apart), the one nearest the cursor is picked, so a click
    always paints what is under it.
    """
    d2 = (display[:, 0] - centre[0]) ** 2 + (display[:, 1] - centre[1]) ** 2
    ok = (display[:, 2] >= 0) & (display[:, 2] <= 1)
    if facing is not None:
        ok &= facing
    idx = np.flatnonzero(ok & (d2 <= radius * radius))
    if not idx.size and pitch > 0 and ok.any():
        near = int(np.argmin(np.where(ok, d2, np.inf)))
        if d2[near] <= (radius + pitch) ** 2:
            idx = np.array([near])
    if zbuffer is not None and idx.size:
        h, w = zbuffer.shape
        x = np.clip(display[idx, 0].astype(np.int64), 0, w - 1)
        y = np.clip(display[idx, 1].astype(np.int64), 0, h - 1)
        idx = idx[display[idx, 2] <= zbuffer[y, x] + depth_tolerance]
    return idx


def segment_distance2(points: np.ndarray, a: tuple[float, float],
                      b: tuple[float, float]) -> np.ndarray:
    """Squared distance of 2-D ``points`` (n, 2+) to the segment from ``a`` to ``b``."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    px, py = points[:, 0] - ax, points[:, 1] - ay
    length2 = dx * dx + dy * dy
    if length2 <= 0.0:
        return px * px + py * py
    t = np.clip((px * dx + py * dy) / length2, 0.0, 1.0)
    ex, ey = px - t * dx, py - t * dy
    return ex * ex + ey * ey


class ScreenIndex:
    """Visible samples bucketed into square screen cells, for brush queries.

    Built once per camera pose (projection, facing test), it answers "which
    samples lie in this rectangle" by reading one contiguous run of the
    cell-sorted order per cell row, so a brush query costs the samples near
    the brush, not all of them.
    """

    def __init__(self, display: np.ndarray, valid: np.ndarray, size: tuple[int, int],
                 cell: float = 16.0):
        self.display = display
        self.cell = float(cell)
        w, h = size
        self.cols = max(int(np.ceil(w / cell)), 1)
        self.rows = max(int(np.ceil(h / cell)), 1)
        cx = np.floor(display[:, 0] / cell)
        cy = np.floor(display[:, 1] / cell)
        inside = valid & (display[:, 0] >= 0) & (display[:, 0] < w) & (display[:, 1] >= 0) \
            & (display[:, 1] < h)  # on screen: a brush never paints what is not shown
        idx = np.flatnonzero(inside)
        key = cy[idx].astype(np.int64) * self.cols + cx[idx].astype(np.int64)
        order = np.argsort(key, kind="stable")
        self.order = idx[order]
        self.starts = np.searchsorted(key[order], np.arange(self.rows * self.cols + 1))

    def candidates(self, lo: tuple[float, float], hi: tuple[float, float]) -> np.ndarray:
        """Indices of the indexed samples in cells overlapping the rectangle [lo, hi]."""
        c0 = max(int(np.floor(lo[0] / self.cell)), 0)
        c1 = min(int(np.floor(hi[0] / self.cell)), self.cols - 1)
        r0 = max(int(np.floor(lo[1] / self.cell)), 0)
        r1 = min(int(np.floor(hi[1] / self.cell)), self.rows - 1)
        if c0 > c1 or r0 > r1:
            return np.empty(0, dtype=np.int64)
        runs = [self.order[self.starts[r * self.cols + c0]: self.starts[r * self.cols + c1 + 1]]
                for r in range(r0, r1 + 1)]
        return np.concatenate(runs) if runs else np.empty(0, dtype=np.int64)

    def pick_segment(self, a: tuple[float, float], b: tuple[float, float], radius: float,
                     zbuffer: np.ndarray | None = None, depth_tolerance: float = 2e-3,
                     pitch: float = 0.0) -> np.ndarray:
        """Visible samples within ``radius`` of the segment a-b: the brush swept from a to b.

        The union of brush stamps at every point of the segment (stamp spacing
        going to zero), so a fast drag leaves a connected swath. When samples
        are farther apart on screen than the brush (zoomed-in texels, ``pitch``
        pixels apart) the one nearest ``b`` is picked, so a click always paints
        what is under it.
        """
        reach = radius + pitch
        lo = (min(a[0], b[0]) - reach, min(a[1], b[1]) - reach)
        hi = (max(a[0], b[0]) + reach, max(a[1], b[1]) + reach)
        cand = self.candidates(lo, hi)
        if not cand.size:
            return cand
        d2 = segment_distance2(self.display[cand], a, b)
        idx = cand[d2 <= radius * radius]
        if not idx.size and pitch > 0:
            end = segment_distance2(self.display[cand], b, b)
            near = int(np.argmin(end))
            if end[near] <= reach * reach:
                idx = cand[near:near + 1]
        if zbuffer is not None and idx.size:
            h, w = zbuffer.shape
            x = np.clip(self.display[idx, 0].astype(np.int64), 0, w - 1)
            y = np.clip(self.display[idx, 1].astype(np.int64), 0, h - 1)
            idx = idx[self.display[idx, 2] <= zbuffer[y, x] + depth_tolerance]
        return np.sort(idx)


class GridPicker:
    """Brush queries on a texture plane (z = 0) from the camera matrix alone.

    The plane's texel centres map to display pixels by a homography, so the
    texels a brush can reach are found by mapping the brush's bounding box
    back onto the plane; only those candidates are projected and tested. No
    per-texel index is built, so a camera move costs nothing for millions of
    texels. The tests are those of ``ScreenIndex.pick_segment``: within
    ``radius`` of the swept segment, on screen, in front of the camera.
    """

    def __init__(self, shape: tuple[int, int], extent: tuple[float, float],
                 matrix: np.ndarray, size: tuple[int, int], facing: bool):
        self.rows, self.cols = shape
        self.width, self.height = extent
        self.matrix = np.asarray(matrix, dtype=np.float64)
        self.size = size
        self.facing = facing
        w, h = size
        to_display = np.array([[w / 2, 0, w / 2], [0, h / 2, h / 2], [0, 0, 1.0]])
        plane = self.matrix[np.ix_([0, 1, 3], [0, 1, 3])]  # (x, y, 1) -> NDC homogeneous
        self._to_plane = np.linalg.inv(to_display @ plane)
        self.pitch = float(np.linalg.norm(np.diff(self.display_of(np.array([0, 1]))[:, :2],
                                                  axis=0))) if self.cols > 1 else 0.0

    def points_of(self, texels: np.ndarray) -> np.ndarray:
        r, c = np.divmod(np.asarray(texels, dtype=np.int64), self.cols)
        return np.column_stack([(c + 0.5) / self.cols * self.width,
                                self.height - (r + 0.5) / self.rows * self.height,
                                np.zeros(len(r))])

    def display_of(self, texels: np.ndarray) -> np.ndarray:
        """(k, 3) display x, y and depth of the given texels (as ``project``)."""
        return project(self.points_of(texels), self.matrix, self.size)

    def texel_box(self, lo: tuple[float, float], hi: tuple[float, float]
                  ) -> tuple[int, int, int, int] | None:
        """(r0, r1, c0, c1) inclusive texel range covering the display rectangle, or None."""
        corners = np.array([[lo[0], lo[1], 1], [hi[0], lo[1], 1], [hi[0], hi[1], 1],
                            [lo[0], hi[1], 1]], dtype=np.float64) @ self._to_plane.T
        hw = corners[:, 2]
        if not (np.all(hw > 0) or np.all(hw < 0)):
            r0, r1, c0, c1 = 0, self.rows - 1, 0, self.cols - 1  # past the horizon: all
        else:
            x = corners[:, 0] / corners[:, 2] / self.width * self.cols
            y = (self.height - corners[:, 1] / corners[:, 2]) / self.height * self.rows
            c0, c1 = int(np.floor(x.min())) - 1, int(np.floor(x.max())) + 1
            r0, r1 = int(np.floor(y.min())) - 1, int(np.floor(y.max())) + 1
        r0, c0 = max(r0, 0), max(c0, 0)
        r1, c1 = min(r1, self.rows - 1), min(c1, self.cols - 1)
        return None if r0 > r1 or c0 > c1 else (r0, r1, c0, c1)

    def pick_segment(self, a: tuple[float, float], b: tuple[float, float],
                     radius: float) -> np.ndarray:
        """Texels (row-major indices) within ``radius`` display pixels of the segment a-b;
        when texels are farther apart than the brush, the one nearest ``b``."""
        empty = np.empty(0, dtype=np.int64)
        if not self.facing:
            return empty
        reach = radius + self.pitch
        box = self.texel_box((min(a[0], b[0]) - reach, min(a[1], b[1]) - reach),
                             (max(a[0], b[0]) + reach, max(a[1], b[1]) + reach))
        if box is None:
            return empty
        r0, r1, c0, c1 = box
        cand = (np.arange(r0, r1 + 1)[:, None] * self.cols
                + np.arange(c0, c1 + 1)[None, :]).ravel()
        disp = self.display_of(cand)
        w, h = self.size
        ok = ((disp[:, 2] >= 0) & (disp[:, 2] <= 1) & (disp[:, 0] >= 0) & (disp[:, 0] < w)
              & (disp[:, 1] >= 0) & (disp[:, 1] < h))
        cand, disp = cand[ok], disp[ok]
        if not cand.size:
            return empty
        idx = cand[segment_distance2(disp, a, b) <= radius * radius]
        if not idx.size and self.pitch > 0:
            end = segment_distance2(disp, b, b)
            near = int(np.argmin(end))
            if end[near] <= reach * reach:
                idx = cand[near:near + 1]
        return np.sort(idx)
