"""Texture sets at their real sizes: propagate file to file, reduced against plain.

``python -m benchmarks.texture_sets --sets ambientcg_metal030 materialx_wood_2k 4k
--repeats 3`` runs ``appedit-viz propagate`` (default settings: the appearance
reduction) in a child process per repeat, and the plain per-sample pipeline
(``--per-sample``) in the same benchmark run where it fits, and prints a Markdown
table of medians: wall time from the command's start to the written output, peak
resident memory of the child (``wait4``), and the ratio reduced / plain.

Set names are folders of ``../shared/data`` (or paths to texture-map folders).
``4k`` is the MaterialX wood 2K set resampled to 4096 x 4096 with bicubic
filtering (Pillow) and written as 8-bit PNG: its values are new, not copies.
The edit: two rectangular strokes (a kd scale of 0.5, and a "keep" stroke with no
edit), 1 % of the texels each.

The plain pipeline needs about 2 GB per million texels, so for sets above
``--plain-max`` texels (default 1.1 M) it is not run and the row's ratio is
taken against the largest plain run of this invocation, scaled per texel (say
so in the table's note).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = (REPO / ".." / "shared" / "data").resolve()
TARGETS = {1: (10.0, 1.0), 2: (20.0, 2.0), 4: (60.0, 4.0)}  # K -> (s, GB), issue 15


def resolve_set(name: str, made: Path) -> Path:
    """A texture-map folder for ``name`` (``4k`` is made from the 2K wood, into ``made``)."""
    if name == "4k":
        return make_4k(SHARED / "materialx_wood_2k", made / "wood_4k")
    path = Path(name)
    return path if path.is_dir() else SHARED / name


def make_4k(source: Path, out: Path) -> Path:
    """Bicubic 2x upsampling of every map of ``source`` into ``out`` (8-bit PNG)."""
    from PIL import Image

    out.mkdir(parents=True, exist_ok=True)
    for f in sorted(source.iterdir()):
        if f.suffix.lower() in (".jpg", ".jpeg", ".png"):
            target = out / (f.stem + ".png")
            if not target.exists():
                img = Image.open(f)
                img.resize((img.width * 2, img.height * 2), Image.Resampling.BICUBIC).save(target)
    return out


def grid_shape(folder: Path) -> tuple[int, int]:
    from PIL import Image

    first = next(f for f in sorted(folder.iterdir())
                 if f.suffix.lower() in (".jpg", ".jpeg", ".png"))
    with Image.open(first) as img:
        return img.height, img.width


def colour_group(folder: Path) -> str:
    """The colour group of the model the folder reads as (``kd``, or ``base_color`` for a
    metallic-roughness set), from a small read."""
    from appedit_viz.materials import load_material

    _, model = load_material(folder, max_size=32)
    return "kd" if "kd" in model.groups else "base_color"


def write_edits(shape: tuple[int, int], path: Path, colour: str = "kd") -> None:
    """Two rectangular strokes of ~1 % of the texels each."""
    h, w = shape

    def rect(r0, r1, c0, c1):
        rows = np.arange(int(r0 * h), int(r1 * h))
        cols = np.arange(int(c0 * w), int(c1 * w))
        return (rows[:, None] * w + cols[None, :]).ravel().tolist()

    edits = {"constraints": [
        {"name": "paint", "samples": rect(0.40, 0.50, 0.10, 0.20),
         "edit": {colour: {"scale": [0.5, 0.5, 0.5]}}},
        {"name": "keep", "samples": rect(0.60, 0.70, 0.70, 0.80), "edit": {}},
    ]}
    path.write_text(json.dumps(edits))


def run_once(folder: Path, edits: Path, work: Path, extra: list[str]) -> dict:
    """One ``propagate`` in a child: wall seconds, peak RSS (bytes) and its report."""
    out, report = work / "out", work / "report.json"
    shutil.rmtree(out, ignore_errors=True)  # a metalness set's write-back needs a new folder
    cmd = [sys.executable, "-m", "appedit_viz.cli", "-q", "propagate", str(folder),
           "--edits", str(edits), "--out", str(out), "--report", str(report), *extra]
    t0 = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - t0
    stderr = child.stderr.read().decode() if child.stderr else ""
    if status != 0:
        raise RuntimeError(f"propagate failed on {folder}: {stderr.strip()}")
    return {"seconds": seconds, "cpu": usage.ru_utime + usage.ru_stime,
            "peak": usage.ru_maxrss * 1024,
            "report": json.loads(report.read_text())}


def measure(folder: Path, repeats: int, work: Path, extra: list[str]) -> dict:
    runs = [run_once(folder, work / "edits.json", work, extra) for _ in range(repeats)]
    core = [sum(r["report"]["timings"].values()) for r in runs]
    return {"seconds": statistics.median(r["seconds"] for r in runs),
            "core": statistics.median(core),
            "peak": statistics.median(r["peak"] for r in runs),
            "cpu": statistics.median(r["cpu"] for r in runs),
            "runs": [round(r["seconds"], 2) for r in runs], "report": runs[-1]["report"]}


def bench(names: list[str], repeats: int, plain_repeats: int, plain_max: int,
          plain_sets: list[str] | None, made: Path) -> str:
    rows, plain_ref = [], None
    with tempfile.TemporaryDirectory(prefix="texture-bench-") as tmp:
        work = Path(tmp)
        for name in names:
            folder = resolve_set(name, made)
            shape = grid_shape(folder)
            write_edits(shape, work / "edits.json", colour_group(folder))
            texels = shape[0] * shape[1]
            reduced = measure(folder, repeats, work, [])
            plain = None
            wanted = plain_sets is None or name in plain_sets
            if texels <= plain_max and plain_repeats > 0 and wanted:
                plain = measure(folder, plain_repeats, work, ["--per-sample"])
                plain_ref = (plain, texels)
            rows.append((name, shape, texels, reduced, plain))
            print(f"{name}: reduced {reduced['runs']} s"
                  + (f", plain {plain['runs']} s" if plain else ""), file=sys.stderr)
    return table(rows, plain_ref, repeats, plain_repeats, plain_max)


def table(rows, plain_ref, repeats: int, plain_repeats: int, plain_max: int) -> str:
    lines = [
        f"Medians of {repeats} run(s) (reduced) and {plain_repeats} (plain), file to file, "
        "one child process per run; peak = the child's maximum resident set; cpu = the "
        "child's user + system seconds (on a shared, overloaded machine the wall time "
        "mostly measures the wait for a core); core = the report's stage timings (distinct "
        "rows to edit), the rest is reading and writing the maps and starting Python.",
        "",
        "| set | texels | distinct | nodes | nodes/texels | reduced wall s | of it core s "
        "| reduced cpu s "
        "| reduced peak GB | target s / GB | plain wall s | plain cpu s | plain peak GB "
        "| wall reduced/plain | cpu reduced/plain |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    for name, shape, texels, red, plain in rows:
        r = red["report"]["reduction"]
        k = max(1, round(shape[1] / 1024))
        target = f"{TARGETS[k][0]:g} / {TARGETS[k][1]:g}" if k in TARGETS else "-"
        if plain is not None:
            plain_cells = (f"{plain['seconds']:.1f} | {plain['cpu']:.1f} | "
                           f"{plain['peak'] / 2**30:.2f} | {red['seconds'] / plain['seconds']:.3f}"
                           f" | {red['cpu'] / plain['cpu']:.3f}")
        elif plain_ref is not None:
            p, n = plain_ref
            f = texels / n
            plain_cells = (f"~{p['seconds'] * f:.0f}* | ~{p['cpu'] * f:.0f}* | "
                           f"~{p['peak'] / 2**30 * f:.1f}* | "
                           f"{red['seconds'] / (p['seconds'] * f):.3f}* | "
                           f"{red['cpu'] / (p['cpu'] * f):.3f}*")
            notes.append((name, texels > plain_max))
        else:
            plain_cells = "not run | - | - | - | -"
        lines.append(
            f"| {name} | {texels:,} | {r['distinct_appearances']:,} | {r['nodes']:,} | "
            f"{r['reduction_ratio']:.4f} | {red['seconds']:.1f} | {red['core']:.1f} | "
            f"{red['cpu']:.1f} | "
            f"{red['peak'] / 2**30:.2f} | "
            f"{target} | {plain_cells} |")
    big = [n for n, too_big in notes if too_big]
    skipped = [n for n, too_big in notes if not too_big]
    scaled = ("its figures are the last plain run of this benchmark scaled per texel (an "
              "underestimate: its graph and solve grow faster than linearly).")
    if big:
        lines += ["", f"* {', '.join(big)}: above ``--plain-max`` the plain pipeline is not "
                  f"run (it needs about 2.2 GB per million texels, and its 1K run already "
                  f"takes minutes here); " + scaled]
    if skipped:
        lines += ["", f"* {', '.join(skipped)}: the plain pipeline was not run (``--plain-sets``, "
                  f"to keep the run short); " + scaled]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", nargs="+", default=["ambientcg_metal030", "4k"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--plain-repeats", type=int, default=1)
    parser.add_argument("--plain-max", type=int, default=1_100_000,
                        help="largest texel count the plain pipeline is run on")
    parser.add_argument("--plain-sets", nargs="*",
                        help="run the plain pipeline on these sets only (default: all that fit)")
    parser.add_argument("--made", default=str(Path(tempfile.gettempdir()) / "texture-bench-sets"),
                        help="where generated sets (4k) are kept between runs")
    parser.add_argument("--out", help="also write the table here")
    args = parser.parse_args(argv)
    text = bench(args.sets, args.repeats, args.plain_repeats, args.plain_max, args.plain_sets,
                 Path(args.made))
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
