"""The paper's Sec. 7 comparisons as a table: every method on the demos' strokes.

    python -m benchmarks.methods [--size paper|small] [--setups fig12,fig13,maple]
                                 [--methods a,b] [--seeds 0,1,2] [--features linear|sqrt]
                                 [--out docs/methods-table.md]

Set-ups (strokes from ``appedit_viz.analysis.paper_setups``):

* ``fig12``: angel, two constraints (gown, shoes, face and hair against the
  silver parts), scored on pure samples;
* ``fig13``: dove, strokes amid the cracks around the beak against the paper
  around them, scored on samples whose dominant region holds at least half
  (``blend <= 0.5``: the cracks are one to two texels wide and mixed); the
  ``cracks`` column is the share of crack texels (coverage > 0.5) whose
  strongest influence is the crack constraint;
* ``maple``: one constraint per region (two strokes each), pure samples.

``paper`` sizes are the paper's sample counts (angel 178,242, dove 239,700,
maple 65,536); ``small`` is a quick check. Each method runs once per
stroke seed (``--seeds``: different strokes on the same features); the
table gives the median over seeds of time, memory and accuracy, the lowest
worst-class accuracy over seeds, and each method's per-stroke time as a
ratio to AppWand's, measured in the same process. AppWand solves from zero
(``warm_start=0``), so no run reuses the previous seed's solution; its
``prepare`` (graph and multigrid, once per dataset) is the first run's.
Memory is tracemalloc's peak (see ``core/methods/compare.py``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from appedit_viz.analysis.paper_setups import SETUPS, strokes
from appedit_viz.core.edits import Constraint
from appedit_viz.core.features import TRANSFORMS
from appedit_viz.core.methods.compare import run_method
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.plugins import REGISTRY, brdf_model, demo_generator, propagation_method

SMALL = {"angel": 20_000, "dove": 120, "maple": 64}


def maple_regions(dataset, seed: int = 0) -> list[Constraint]:
    """One constraint per maple region, two strokes of pure samples each."""
    rng = np.random.default_rng(seed)
    lab, blend = dataset.extras["labels"], dataset.extras["blend"]
    return [Constraint(f"region{k}", strokes(dataset, np.flatnonzero((lab == k) & (blend <= 0)),
                                             2, 8, rng)) for k in np.unique(lab)]


ALL_SETUPS = {**SETUPS, "maple": ("maple", maple_regions, 0.02)}


def run_setup(name: str, size: str, methods: list[str], seeds: list[int], log=print,
              features: str | None = None) -> list[dict]:
    demo, make, max_blend = ALL_SETUPS[name]
    t0 = time.perf_counter()
    data = demo_generator(demo)(size=None if size == "paper" else SMALL[demo])
    model = brdf_model(data.model, data.param_names)
    settings = PropagationSettings()
    if features is not None:
        settings.feature_transform = features
    prop = Propagator(data, model, settings)
    prop.features()
    log(f"{name}: {demo}, {data.n_samples} samples, {settings.feature_transform} features "
        f"{prop.timings['features']:.1f} s "
        f"(set-up {time.perf_counter() - t0:.1f} s)")
    labels, blend = data.extras["labels"], data.extras.get("blend")
    crack = data.extras["crack"] > 0.5 if "crack" in data.extras else None
    strokes_of = {seed: make(data, seed) for seed in seeds}
    rows = []
    for method_name in methods:
        options = {"warm_start": 0} if method_name == "appwand" else {}
        runs = [run_method(propagation_method(method_name, options), prop, strokes_of[seed],
                           labels, blend, max_blend) for seed in seeds]
        worst = [r.scores["worst_accuracy"] for r in runs]
        row = {
            "setup": name, "demo": demo, "samples": data.n_samples, "method": method_name,
            "prepare": runs[0].prepare_seconds,
            "seconds": statistics.median(r.influence.seconds for r in runs),
            "memory_mb": statistics.median(r.peak_bytes for r in runs) / 2**20,
            "worst": statistics.median(worst), "worst_min": min(worst),
            "overall": statistics.median(r.scores["accuracy"] for r in runs),
            "per_class": {k: statistics.median(r.scores["per_class"][k]["accuracy"] for r in runs)
                          for k in runs[0].scores["per_class"]
                          if all(k in r.scores["per_class"] for r in runs)},
            "cracks": None if crack is None else statistics.median(
                float(np.mean(r.influence.assignment()[crack] == 0)) for r in runs),
            "seeds": len(seeds),
        }
        rows.append(row)
        log(f"  {method_name:14s} prepare {row['prepare']:6.2f} s  strokes {row['seconds']:7.2f} s"
            f"  {row['memory_mb']:8.1f} MB  worst class " + " ".join(f"{w:.3f}" for w in worst)
            + f"  overall {row['overall']:.3f}"
            + ("" if row["cracks"] is None else f"  cracks {row['cracks']:.3f}"))
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| set-up | samples | method | prepare (s) | strokes (s) | vs AppWand | peak MB "
             "| worst class, median (min) | overall | per class (label: accuracy) | cracks |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    base = {r["setup"]: r["seconds"] for r in rows if r["method"] == "appwand"}
    for r in rows:
        ratio = f"{r['seconds'] / base[r['setup']]:.2f}x" if base.get(r["setup"]) else "-"
        cracks = "-" if r["cracks"] is None else f"{r['cracks']:.3f}"
        per = " ".join(f"{k}: {v:.2f}" for k, v in r["per_class"].items())
        lines.append(f"| {r['setup']} | {r['samples']:,} | {r['method']} | {r['prepare']:.2f} "
                     f"| {r['seconds']:.2f} | {ratio} | {r['memory_mb']:.1f} "
                     f"| {r['worst']:.3f} ({r['worst_min']:.3f}) | {r['overall']:.3f} "
                     f"| {per} | {cracks} |")
    seeds = rows[0]["seeds"] if rows else 0
    lines.append(f"\nMedians over {seeds} stroke seed(s) per set-up, one process.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.methods", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", choices=["paper", "small"], default="paper")
    p.add_argument("--setups", default="fig12,fig13,maple")
    p.add_argument("--methods", default=",".join(
        ["appwand", "kmeans", "cmeans", "factorisation", "image-space", "appprop"]))
    p.add_argument("--seeds", default="0,1,2", help="stroke seeds (one run each)")
    p.add_argument("--features", choices=TRANSFORMS,
                   help="feature transform (default: the Propagator's, the paper's distance)")
    p.add_argument("--out", help="write the markdown table here")
    args = p.parse_args(argv)
    setups = [s for s in args.setups.split(",") if s]
    methods = [m for m in args.methods.split(",") if m]
    bad = [s for s in setups if s not in ALL_SETUPS] + [
        m for m in methods if m not in REGISTRY.names("method")]
    try:
        seeds = [int(v) for v in args.seeds.split(",") if v.strip()]
    except ValueError:
        seeds = []
    if bad or not seeds:
        print(f"benchmarks.methods: error: unknown set-up or method {bad}, or no seeds",
              file=sys.stderr)
        return 2
    rows = []
    for s in setups:
        rows += run_setup(s, args.size, methods, seeds, features=args.features)
    table = markdown(rows)
    print(table)
    if args.out:
        from appedit_viz.core.atomic import write_text_atomic

        write_text_atomic(args.out, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
