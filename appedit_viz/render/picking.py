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
