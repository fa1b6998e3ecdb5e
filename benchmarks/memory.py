"""Peak resident memory: of a block of this process, and of a child process."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parent.parent  # where ``benchmarks`` imports from


class PeakRSS:
    """Peak resident memory while the block runs.

    On Linux the kernel's own high-water mark is reset on entry (``5`` to
    ``/proc/self/clear_refs``) and read on exit: exact, and nothing runs
    beside the timed code. The fallback, a thread polling the RSS every 3 ms,
    misses short peaks and takes time from the code it measures.
    """

    def __enter__(self):
        self.peak = _rss()
        self._exact = _reset_high_water_mark()
        if not self._exact:
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self._watch, daemon=True)
            self._thread.start()
        return self

    def _watch(self):
        while not self._stop.wait(0.003):
            self.peak = max(self.peak, _rss())

    def __exit__(self, *exc):
        if self._exact:
            self.peak = max(self.peak, _high_water_mark() or 0)
        else:
            self._stop.set()
            self._thread.join()
        self.peak = max(self.peak, _rss())
        return False

    @property
    def mb(self) -> float:
        return self.peak / 2**20


def _reset_high_water_mark() -> bool:
    """Reset this process's peak RSS (VmHWM); False where the kernel does not allow it."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return _high_water_mark() is not None


def _high_water_mark() -> int | None:
    """This process's peak RSS in bytes (VmHWM), None if unknown."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _rss() -> int:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:  # not Linux: ru_maxrss is the best we have
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


PEAK_SNIPPET = (
    "import atexit, os, sys\n"
    "def _peak():\n"
    "    hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')]\n"
    "    open(os.environ['APPEDIT_BENCH_PEAK'], 'w').write(hwm[0].split()[1] if hwm else '0')\n"
    "atexit.register(_peak)\n"
)


def run_process(code: str, argv: list[str], folder: Path) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of ``python -c code argv``; raises if it fails.

    The peak is the child's own VmHWM, written at exit: ``ru_maxrss`` of a
    forked child would include the parent's pages at fork time. The child
    finds ``benchmarks`` from any working directory (the checkout on its path).
    """
    peak_file = folder / "peak.txt"
    path = os.pathsep.join(p for p in (str(CHECKOUT), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, APPEDIT_BENCH_PEAK=str(peak_file), PYTHONPATH=path)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PEAK_SNIPPET + code, *argv], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        err = proc.stderr.decode(errors="replace").strip()[-300:]
        raise RuntimeError(f"{' '.join(argv[:2])} failed: {err}")
    peak_kb = float(peak_file.read_text() or 0) if peak_file.exists() else float("nan")
    return seconds, peak_kb / 1024
