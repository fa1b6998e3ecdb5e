"""Launch to the first window on screen, for ``appedit-viz gui`` and ``gui FILE``.

Run under a display (Xvfb)::

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python -m benchmarks.launch --repeats 5

Each run starts a new process with ``APPEDIT_VIZ_REPORT_SHOWN=1``; the process
prints when its first window (the splash) is on screen, its CPU seconds by
then and whether numpy or VTK were loaded; the benchmark then stops it.
Baselines measured in the same run:

- floor: a bare interpreter showing the same splash (``qt.launch.show_splash``),
  the least any launch can cost: what the command line adds is the difference;
- heavy: importing the main window's modules (numpy, the core, VTK, pyvista),
  what a launch that loaded them before its first window would wait for;
- with ``--baseline DIR`` (a checkout of another commit, e.g. made by
  ``git worktree add /tmp/base main``): ``gui`` of that tree's code, run with
  this interpreter and ``PYTHONPATH=DIR``.

Medians are printed with the machine gauge (``benchmarks.gui.speed_gauge``
workload) so that numbers from a loaded machine can be read against it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SHOWN_ENV = "APPEDIT_VIZ_REPORT_SHOWN"
FLOOR = ("import sys\n"
         "from PyQt6.QtWidgets import QApplication\n"
         "from appedit_viz.qt.launch import show_splash\n"
         "show_splash(QApplication(sys.argv[:1]), 'floor')\n")
HEAVY = ("import time\n"
         "t = time.perf_counter()\n"
         "import appedit_viz.qt.app\n"
         "print(time.perf_counter() - t)\n")


def cli_command() -> list[str]:
    """The console script next to this interpreter (what users run), else ``-m``."""
    exe = Path(sys.executable).with_name("appedit-viz")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "appedit_viz.cli"]


def shown(command: list[str], env: dict | None = None, timeout: float = 120.0,
          cwd: Path | None = None) -> dict:
    """Seconds from process start to its first window, its CPU seconds then, and what
    it had loaded; the process is stopped once it said so."""
    env = dict(env or os.environ, **{SHOWN_ENV: "1"})
    start = time.time()
    proc = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True, cwd=cwd)
    try:
        deadline = time.monotonic() + timeout
        for line in proc.stderr:
            if line.startswith(SHOWN_ENV):
                fields = line.split()
                info = dict(f.split("=", 1) for f in fields[2:])
                return {"seconds": float(fields[1]) - start,  # older trees say less
                        "cpu": float(info.get("cpu", "nan")),
                        "numpy": info.get("numpy_loaded", "?"), "vtk": info["vtk_loaded"]}
            if time.monotonic() > deadline:
                break
        raise RuntimeError(f"{' '.join(command)}: no window reported")
    finally:
        proc.kill()
        proc.wait()
        proc.stderr.close()


def heavy_import_seconds() -> float:
    out = subprocess.run([sys.executable, "-c", HEAVY], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.split()[-1])


def demo_file(folder: Path) -> Path:
    """A patches demo material to open (490 texels a side: 240,100 samples)."""
    path = folder / "patches.npz"
    subprocess.run([*cli_command(), "-q", "demo", "patches", "--size", "490", "--out",
                    str(path)], check=True, capture_output=True)
    return path


def isolated_env(folder: Path) -> dict:
    """Fresh settings and autosave folder: the runs touch nothing of the user's."""
    return dict(os.environ, XDG_CONFIG_HOME=str(folder / "config"),
                APPEDIT_VIZ_AUTOSAVE_DIR=str(folder / "autosave"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", type=Path, help="a checkout whose `gui` is compared")
    args = parser.parse_args(argv)
    from benchmarks.gui import speed_gauge

    folder = Path(tempfile.mkdtemp())
    env = isolated_env(folder)
    material = demo_file(folder)
    gauge0 = speed_gauge()
    cases = {"appedit-viz gui": [*cli_command(), "gui"],
             "appedit-viz gui FILE": [*cli_command(), "gui", str(material)],
             "floor: bare splash": [sys.executable, "-c", FLOOR]}
    envs = {name: env for name in cases}
    cwds: dict[str, Path | None] = {name: None for name in cases}
    if args.baseline:
        name = f"baseline {args.baseline.name}: gui"
        cases[name] = [sys.executable, "-m", "appedit_viz.cli", "gui"]
        envs[name] = dict(env, PYTHONPATH=str(args.baseline.resolve()))
        cwds[name] = args.baseline  # ``-m`` puts the working folder first on sys.path
    runs: dict[str, list[dict]] = {name: [] for name in cases}
    heavy = []
    for _ in range(args.repeats):  # interleaved, so that load changes hit every case alike
        for name, command in cases.items():
            runs[name].append(shown(command, envs[name], cwd=cwds[name]))
        heavy.append(heavy_import_seconds())
    gauge1 = speed_gauge()
    med = statistics.median
    floor = med(r["seconds"] for r in runs["floor: bare splash"])
    print(f"window shown after launch, medians of {args.repeats}")
    for name, rs in runs.items():
        seconds = med(r["seconds"] for r in rs)
        loaded = " / ".join(max(r[m] for r in rs) for m in ("numpy", "vtk"))
        print(f"  {name:26s} {seconds:6.2f} s  cpu {med(r['cpu'] for r in rs):5.2f} s  "
              f"{seconds / floor:4.2f} x floor  numpy/vtk loaded: {loaded}")
    print(f"  {'heavy: import qt.app':26s} {med(heavy):6.2f} s  (not waited for)")
    print(f"  machine gauge (start / end) {gauge0 * 1000:.1f} / {gauge1 * 1000:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
