"""A stroke's solve job from its start to its first preview, headless, as the GUI runs it.

Run::

    .venv/bin/python benchmarks/first_preview.py --size 490

It opens the patches demo (``--size`` texels a side; 490 is 240,100 samples),
prepares the graph and the multigrid, then paints ``--strokes`` strokes, each
on a new constraint (as the GUI benchmark does), and runs each stroke's solve
as the GUI's solve job does (``run_solve`` with a ``PreviewDiff`` against what
the document shows, on the graph's nodes): the time from the job's start to
its first preview handed to the GUI thread, and the whole solve. Strokes
alternate (in pairs, so that both see the same mean number of constraints)
between the current way, whose first preview is the coarse-corrected start
(its coarse steps preconditioned additively on level 1) sent as soon as it is
made, and the previous way (a V-cycle below level 0 for two coarse steps, the
preview sent once CG formed the start's residual), the in-process baseline;
the set-up both share (the coarse terms of added paint written in place, the
warm start's residual on its support rows only) is new on both sides, so
compare with an older checkout for the rest. Both previews are the same
smoothed start and both solve to the same tolerance (tests check the numbers).
Wall time and process CPU are
both given (on a loaded machine they part), with the machine-speed gauge.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

WAYS = ("current", "previous")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=490, help="texels a side (490: 240k)")
    parser.add_argument("--strokes", type=int, default=16)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.progress import Progress
    from appedit_viz.core.solvers.interactive import COARSE_START_CYCLE, COARSE_START_STEPS
    from appedit_viz.model.document import Document
    from appedit_viz.model.painting import (
        PreviewDiff,
        preview_start,
        run_solve,
        solve_reduction,
    )
    from appedit_viz.plugins import brdf_model
    from benchmarks.gui import speed_gauge

    gauge0 = speed_gauge()
    ds = make_patches(size=args.size, seed=3, count=12)
    doc = Document(ds, brdf_model("ward", ds.param_names), source="demo:patches")
    doc.propagator.prepare()
    mg = doc.propagator.multigrid()
    rng = np.random.default_rng(0)
    span = min(20_000, doc.n_samples // 4)
    runs: dict[str, list[dict]] = {way: [] for way in WAYS}
    for k in range(args.strokes):
        way = WAYS[0] if k % 4 in (1, 2) else WAYS[1]  # 0 1 1 0 0 1 1 0: same mean C
        now = way == "current"
        mg.early_preview, mg.start_cycle, mg.start_steps = (
            (True, COARSE_START_CYCLE, COARSE_START_STEPS) if now else (False, "v", 2))
        doc.add_constraint()
        start = int(rng.integers(0, doc.n_samples - span))
        doc.begin_stroke()
        doc.stroke_paint(np.arange(start, start + span, 2))
        doc.end_stroke()
        request = doc.solve_request()
        reduction = solve_reduction(doc.propagator)
        shown_start, width = preview_start(doc, request.cids, reduction)
        first: list[tuple[float, float]] = []
        t0, c0 = time.perf_counter(), time.process_time()
        shown = PreviewDiff(shown_start, width)  # made in the job, as the GUI's is

        def preview(_it: int, values: np.ndarray, shown=shown, first=first, t0=t0,
                    c0=c0) -> None:
            if not first:
                shown.update(values)
                first.append((time.perf_counter() - t0, time.process_time() - c0))

        outcome = run_solve(doc.propagator, request, Progress(), preview=preview)
        total = time.perf_counter() - t0
        runs[way].append({"wall": first[0][0], "cpu": first[0][1], "solve": total,
                          "iterations": outcome.iterations})
        doc.set_influence(request.cids, outcome.node_values if reduction is not None
                          else outcome.values, request.revision, reduction=outcome.reduction)
    mg.early_preview, mg.start_cycle, mg.start_steps = (True, COARSE_START_CYCLE,
                                                         COARSE_START_STEPS)
    gauge1 = speed_gauge()
    report(runs, doc.n_samples, args.strokes, (gauge0, gauge1))
    return 0


def report(runs: dict[str, list[dict]], n_samples: int, strokes: int,
           gauges: tuple[float, float]) -> None:
    med = statistics.median
    print(f"job start -> first preview emitted, medians of {strokes // 2} strokes each "
          f"({n_samples} samples, C = 1..{strokes}; machine gauge "
          f"{gauges[0] * 1000:.1f} / {gauges[1] * 1000:.1f} ms)")
    for way in WAYS:
        r = runs[way]
        print(f"  {way:8s}: first preview {med(x['wall'] for x in r) * 1000:7.1f} ms wall, "
              f"{med(x['cpu'] for x in r) * 1000:7.1f} ms cpu; whole solve "
              f"{med(x['solve'] for x in r) * 1000:7.1f} ms, "
              f"{med(x['iterations'] for x in r):.0f} iterations")
    now, before = runs["current"], runs["previous"]
    print(f"  ratio (current / previous): first preview wall "
          f"{med(x['wall'] for x in now) / med(x['wall'] for x in before):.2f}, cpu "
          f"{med(x['cpu'] for x in now) / med(x['cpu'] for x in before):.2f}; whole solve "
          f"{med(x['solve'] for x in now) / med(x['solve'] for x in before):.2f}")


if __name__ == "__main__":
    sys.exit(main())
