"""``python -m benchmarks.texel_placement``: texels placed on a mesh through its uvs.

Times ``obj_mesh.covering_triangles`` (vectorised over triangle-texel pairs)
against the per-triangle loop it replaced, kept here as the baseline, on the
same synthetic uv grid in the same process; prints medians, the ratio and
whether both give the same owners and barycentric coordinates.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from appedit_builtins.formats.obj_mesh import ObjMesh, covering_triangles


def per_triangle_loop(mesh: ObjMesh, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """The baseline: one numpy pass per triangle over its uv bounding box."""
    owner = np.full(rows * cols, -1, dtype=np.int64)
    bary = np.zeros((rows * cols, 3))
    tri_uv = mesh.uv[mesh.faces] * (cols, rows)
    tri_uv[..., 1] = rows - tri_uv[..., 1]
    for t, (a, b, c) in enumerate(tri_uv):
        lo = np.maximum(np.floor(np.minimum(np.minimum(a, b), c) - 0.5), 0).astype(int)
        hi = np.minimum(np.ceil(np.maximum(np.maximum(a, b), c) - 0.5),
                        (cols - 1, rows - 1)).astype(int)
        if (hi < lo).any():
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        p = np.column_stack([xs.ravel() + 0.5, ys.ravel() + 0.5])
        m = np.array([[b[0] - a[0], c[0] - a[0]], [b[1] - a[1], c[1] - a[1]]])
        det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
        if abs(det) < 1e-15:
            continue
        d = p - a
        w1 = (d[:, 0] * m[1, 1] - d[:, 1] * m[0, 1]) / det
        w2 = (d[:, 1] * m[0, 0] - d[:, 0] * m[1, 0]) / det
        w = np.column_stack([1.0 - w1 - w2, w1, w2])
        inside = (w >= -1e-9).all(axis=1)
        idx = ys.ravel()[inside] * cols + xs.ravel()[inside]
        free = owner[idx] < 0
        owner[idx[free]] = t
        bary[idx[free]] = w[inside][free]
    return owner, bary


def uv_grid_mesh(quads: int, seed: int = 0) -> ObjMesh:
    """A jittered quads x quads grid of triangles covering the unit uv square."""
    g = np.linspace(0.0, 1.0, quads + 1)
    u, v = np.meshgrid(g, g)
    uv = np.column_stack([u.ravel(), v.ravel()])
    inner = (uv > 0).all(axis=1) & (uv < 1).all(axis=1)
    uv[inner] += np.random.default_rng(seed).uniform(-0.3, 0.3, (inner.sum(), 2)) / quads
    k = np.arange(quads * (quads + 1)).reshape(quads, quads + 1)[:, :quads].ravel()
    faces = np.concatenate([np.column_stack([k, k + 1, k + quads + 2]),
                            np.column_stack([k, k + quads + 2, k + quads + 1])])
    vertices = np.column_stack([uv, np.zeros(len(uv))])
    return ObjMesh(vertices, uv, faces, np.arange(len(uv)))


def median_time(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.texel_placement")
    parser.add_argument("--quads", type=int, default=150, help="grid side (2 q^2 triangles)")
    parser.add_argument("--texels", type=int, default=512, help="texture side")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    mesh, n = uv_grid_mesh(args.quads), args.texels
    loop_s, (o1, b1) = median_time(lambda: per_triangle_loop(mesh, n, n), args.repeats)
    vec_s, (o2, b2) = median_time(lambda: covering_triangles(mesh, n, n), args.repeats)
    same = np.array_equal(o1, o2) and np.abs(b1 - b2).max() < 1e-12
    print(f"{len(mesh.faces)} triangles, {n}x{n} texels, median of {args.repeats}: "
          f"loop {loop_s:.3f} s, vectorised {vec_s:.3f} s, ratio {loop_s / vec_s:.1f}x, "
          f"same result: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
