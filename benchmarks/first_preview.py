"""A stroke's solve to its first preview, headless, as the GUI's solve job runs it.

Run::

    .venv/bin/python benchmarks/first_preview.py --size 490

It opens the patches demo (``--size`` texels a side; 490 is 240,100 samples),
prepares the graph and the multigrid, then paints ``--strokes`` strokes, each
on a new constraint (as the GUI benchmark does), and times each solve from
its start to its first preview, turned into (C, N) influences and diffed
against what was shown, as the job does. Strokes alternate (in pairs, so
that both see the same mean number of constraints) between the
current solver, whose first preview is its coarse-corrected start
(iteration 0), and the same solver previewing from iteration 1 on (the
previous way), which is the in-process baseline. Wall time and process CPU
are both given: on a loaded machine they part.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=490, help="texels a side (490: 240k)")
    parser.add_argument("--strokes", type=int, default=16)
    args = parser.parse_args(argv)
    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.progress import Progress
    from appedit_viz.core.solvers import multigrid
    from appedit_viz.model.document import Document
    from appedit_viz.model.painting import PreviewDiff, run_solve
    from appedit_viz.plugins import brdf_model

    ds = make_patches(size=args.size, seed=3, count=12)
    doc = Document(ds, brdf_model("ward", ds.param_names), source="demo:patches")
    doc.propagator.prepare()
    rng = np.random.default_rng(0)
    span = min(20_000, doc.n_samples // 4)
    firsts: dict[str, list[tuple[float, float]]] = {"iteration 0": [], "iteration 1": []}
    current = multigrid.block_pcg

    def from_iteration_1(*args, **kwargs):
        return current(*args, **{**kwargs, "preview_start": False})
    for k in range(args.strokes):
        now = k % 4 in (1, 2)  # 0 1 1 0 0 1 1 0 ...: both ways see the same mean C
        mode = "iteration 0" if now else "iteration 1"
        multigrid.block_pcg = current if now else from_iteration_1
        doc.add_constraint()
        start = int(rng.integers(0, doc.n_samples - span))
        doc.begin_stroke()
        doc.stroke_paint(np.arange(start, start + span, 2))
        doc.end_stroke()
        request = doc.solve_request()
        t0, c0 = time.perf_counter(), time.process_time()
        shown = PreviewDiff([doc.influence_of(cid) for cid in request.cids], doc.n_samples)
        seen: list[tuple[float, float]] = []

        def preview(_it: int, values: np.ndarray, shown=shown, seen=seen, t0=t0,
                    c0=c0) -> None:
            if not seen:
                shown.update(values)
                seen.append((time.perf_counter() - t0, time.process_time() - c0))

        try:
            outcome = run_solve(doc.propagator, request, Progress(), preview=preview)
        finally:
            multigrid.block_pcg = current
        doc.set_influence(request.cids, outcome.values, request.revision)
        firsts[mode].extend(seen)
    med = statistics.median
    print(f"first preview of a stroke's solve, medians of {args.strokes // 2} each "
          f"({doc.n_samples} samples, C = 1..{args.strokes})")
    for mode, runs in firsts.items():
        print(f"  first preview at {mode}: {med(w for w, _ in runs) * 1000:7.1f} ms wall, "
              f"{med(c for _, c in runs) * 1000:7.1f} ms cpu")
    now, before = firsts["iteration 0"], firsts["iteration 1"]
    print(f"  ratio (iteration 0 / iteration 1): wall "
          f"{med(w for w, _ in now) / med(w for w, _ in before):.2f}, cpu "
          f"{med(c for _, c in now) / med(c for _, c in before):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
