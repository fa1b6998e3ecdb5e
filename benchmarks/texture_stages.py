"""Where a file-to-file propagate of a texture set spends its time and memory, per stage.

``python -m benchmarks.texture_stages SET [--profile N]`` runs, in this process,
what ``appedit-viz propagate SET --edits E --out OUT`` runs (the edits of
``benchmarks.texture_sets``) and prints per stage: wall and CPU seconds, the
peak resident set during the stage (Linux: ``/proc/self/clear_refs`` resets
the high-water mark before each stage) and the resident set after it. With
``--profile N`` it also prints the N most expensive functions of each stage
(cProfile, cumulative time). ``SET`` as in ``benchmarks.texture_sets`` (``4k``
is made from the 2K wood set).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from benchmarks.texture_sets import colour_group, grid_shape, resolve_set, write_edits


def _status_kb(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def _reset_peak() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def run_stage(name: str, fn: Callable[[], object], profile: int, rows: list) -> object:
    """Call ``fn`` and append (name, wall s, cpu s, peak GB, rss GB after) to ``rows``."""
    _reset_peak()
    prof = cProfile.Profile() if profile else None
    t0, c0 = time.perf_counter(), time.process_time()
    if prof is not None:
        prof.enable()
    result = fn()
    if prof is not None:
        prof.disable()
    rows.append((name, time.perf_counter() - t0, time.process_time() - c0,
                 _status_kb("VmHWM") / 2**20, _status_kb("VmRSS") / 2**20))
    if prof is not None:
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("cumulative").print_stats(profile)
        print(f"--- {name}\n" + "\n".join(out.getvalue().splitlines()[6:]), file=sys.stderr)
    return result


def stages(folder: Path, work: Path, profile: int) -> list:
    from appedit_viz.core.editfile import load_edit_file
    from appedit_viz.core.propagation import PropagationSettings, Propagator
    from appedit_viz.materials import load_material, save_material

    edits = work / "edits.json"
    write_edits(grid_shape(folder), edits, colour_group(folder))
    rows: list = []
    dataset, model = run_stage("read", lambda: load_material(folder), profile, rows)
    constraints = load_edit_file(edits, model, dataset.n_samples).constraints
    prop = Propagator(dataset, model, PropagationSettings())
    edited, _, report = run_stage(
        "propagate", lambda: prop.run(constraints, in_place=True), profile, rows)
    run_stage("write", lambda: save_material(work / "out", edited), profile, rows)
    rows.append(("(core stages)", sum(report["timings"].values()), float("nan"),
                 float("nan"), float("nan")))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("set")
    parser.add_argument("--profile", type=int, default=0,
                        help="print this many functions of each stage's profile")
    parser.add_argument("--made", default=str(Path(tempfile.gettempdir()) / "texture-bench-sets"))
    args = parser.parse_args(argv)
    folder = resolve_set(args.set, Path(args.made))
    with tempfile.TemporaryDirectory(prefix="texture-stages-") as tmp:
        rows = stages(folder, Path(tmp), args.profile)
    print(f"{args.set}: {folder}\n\n| stage | wall s | cpu s | peak GB | rss after GB |\n"
          "|---|---|---|---|---|")
    for name, wall, cpu, peak, rss in rows:
        print(f"| {name} | {wall:.2f} | {cpu:.2f} | {peak:.2f} | {rss:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
