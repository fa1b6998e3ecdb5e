"""Where a one-shot ``propagate`` spends its time, ours against the baseline, per stage.

``python -m benchmarks.oneshot maple dove [--repeats N]`` writes each dataset's
material and edits as ``python -m benchmarks`` does, then runs, alternately and
each in a fresh process, what its propagate row times: ``appedit-viz propagate``
with the product's defaults and ``benchmarks.baseline.propagate``. Per stage it
prints the median wall seconds inside the child (ours from the CLI's report,
the baseline's from its stage clock), the child's whole wall time and CPU
seconds (user + system), and the ratio. "start-up and the rest" is the child's
wall time less its stages: the interpreter, imports, and for ours the kernel
loads the solve waits for, the report and the exit.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from appedit_viz.core.errors import InputError
from benchmarks.data import load_case, make_strokes
from benchmarks.memory import run_process
from benchmarks.runs import _children_cpu, param_difference, write_inputs

# As the ``appedit-viz`` script runs it: ``main()`` reads the process's own command line.
OURS = "from appedit_viz.cli import main\nsys.argv[0] = 'appedit-viz'\nsys.exit(main())\n"
BASE = ("import json\n"
        "from benchmarks.baseline import propagate\n"
        "timings = {}\n"
        "code = propagate(*sys.argv[1:4], timings=timings)\n"
        "open(sys.argv[4], 'w').write(json.dumps(timings))\n"
        "sys.exit(code)\n")
# Our report's stages, in pipeline order, and the baseline's (one name where they match).
OUR_STAGES = ("read", "distinct", "features", "reduction", "graph", "solver_setup", "solve",
              "edit", "write")
BASE_STAGES = ("read", "features", "graph", "solve", "edit", "write")


def run_ours(material: Path, edits: Path, folder: Path) -> dict:
    """One fresh ``appedit-viz propagate``: its stages, wall, CPU and peak MB."""
    report = folder / "ours_report.json"
    cpu = _children_cpu()
    wall, mb = run_process(OURS, ["-q", "propagate", str(material), "--edits", str(edits),
                                  "--out", str(folder / "ours_out.npz"), "--report",
                                  str(report)], folder)
    data = json.loads(report.read_text())
    stages = {**data["timings"], "read": data["files"]["read_seconds"],
              "write": data["files"]["write_seconds"]}
    return {"stages": stages, "wall": wall, "cpu": _children_cpu() - cpu, "mb": mb,
            "solver": (data.get("solver_used") or {}).get("solver", data["solver"]),
            "nodes": data["reduction"]["nodes"]}


def run_base(material: Path, edits: Path, folder: Path) -> dict:
    """One fresh ``benchmarks.baseline.propagate``: its stages, wall, CPU and peak MB."""
    stages_file = folder / "base_stages.json"
    cpu = _children_cpu()
    wall, mb = run_process(BASE, [str(material), str(edits), str(folder / "base_out.npz"),
                                  str(stages_file)], folder)
    return {"stages": json.loads(stages_file.read_text()), "wall": wall,
            "cpu": _children_cpu() - cpu, "mb": mb}


def measure(name: str, repeats: int, log) -> dict:
    """Alternate ours and the baseline ``repeats`` times on one dataset."""
    case = load_case(name, log)
    runs: dict[str, list[dict]] = {"ours": [], "base": []}
    with tempfile.TemporaryDirectory(prefix="appedit-oneshot-") as tmp:
        folder = Path(tmp)
        material, edits = write_inputs(case, make_strokes(case.dataset), folder)
        for r in range(repeats):
            log(f"oneshot: {name}: repeat {r + 1}/{repeats}")
            runs["ours"].append(run_ours(material, edits, folder))
            runs["base"].append(run_base(material, edits, folder))
        difference = param_difference(folder / "ours_out.npz", folder / "base_out.npz")
    return {"name": name, "source": case.source, "samples": case.dataset.n_samples,
            "runs": runs, "difference": difference}


def _median(runs: list[dict], key: str, stage: bool = False) -> float:
    values = [r["stages"].get(key, np.nan) if stage else r[key] for r in runs]
    return float(np.median(values))


def _fmt(seconds: float) -> str:
    return "-" if not np.isfinite(seconds) else f"{seconds:.2f}"


def render(result: dict) -> list[str]:
    """One dataset's Markdown table: stages, start-up, whole process, CPU, ratio."""
    ours, base = result["runs"]["ours"], result["runs"]["base"]
    last = ours[-1]
    lines = [f"### {result['name']}: {result['source']}, {result['samples']} samples, "
             f"{last['nodes']} nodes, solver {last['solver']}; {len(ours)} repeat(s); "
             f"edited parameters within {result['difference']:.1e} of the baseline's", "",
             "| stage | ours (s) | baseline (s) |", "|---|---|---|"]
    for key in OUR_STAGES:
        theirs = _median(base, key, True) if key in BASE_STAGES else np.nan
        lines.append(f"| {key} | {_fmt(_median(ours, key, True))} | {_fmt(theirs)} |")
    rest_ours = float(np.median([r["wall"] - sum(r["stages"].get(k, 0.0) for k in OUR_STAGES)
                                 for r in ours]))
    rest_base = float(np.median([r["wall"] - sum(r["stages"].values()) for r in base]))
    wall_o, wall_b = _median(ours, "wall"), _median(base, "wall")
    cpu_o, cpu_b = _median(ours, "cpu"), _median(base, "cpu")
    lines += [f"| start-up and the rest | {_fmt(rest_ours)} | {_fmt(rest_base)} |",
              f"| **process, wall** | **{_fmt(wall_o)}** | **{_fmt(wall_b)}** |",
              f"| process, CPU (user + system) | {_fmt(cpu_o)} | {_fmt(cpu_b)} |",
              f"| peak MB | {_median(ours, 'mb'):.0f} | {_median(base, 'mb'):.0f} |", "",
              f"Ratio ours / baseline: wall {wall_o / wall_b:.3f} x, CPU "
              f"{cpu_o / cpu_b:.3f} x (target <= 0.2 x).", ""]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.oneshot",
                                     description="a one-shot propagate's stages, ours "
                                                 "against the baseline")
    parser.add_argument("sizes", nargs="+", help="demo datasets or sample counts")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        if args.repeats < 1:
            raise InputError(f"--repeats must be at least 1, got {args.repeats}")
        load = os.getloadavg()[0]
        results = [measure(name, args.repeats, log) for name in args.sizes]
    except InputError as err:
        print(f"python -m benchmarks.oneshot: error: {err}", file=sys.stderr)
        return 2
    print(f"`python -m benchmarks.oneshot {' '.join(args.sizes)} --repeats {args.repeats}`; "
          f"load average (1 min) {load:.1f} / {os.getloadavg()[0]:.1f}\n")
    for result in results:
        print("\n".join(render(result)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
