"""The real window under synthetic input: stalls, paint rate, preview latency, idle cost.

Run under a display (Xvfb)::

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/gui.py --size 490

It opens the main window on the patches demo (``--size`` texels a side; 490
is 240,100 samples), waits for the graph, then measures, each ``--repeats``
times (medians reported):

- longest GUI-thread stall while a solve runs and while a graph rebuild runs:
  a 10 ms QTimer records how late it fires (its lateness is the stall); each
  rebuild is measured twice, with the split texel units made in a worker and
  (the in-process baseline) on the GUI thread, at alternating new alphas;
- paint events handled per second during a 60-step drag fed at 100 Hz, and
  the same drag through the previous way of painting (every event a full
  re-colour and a synchronous render), as the in-process baseline;
- stroke release to the first rendered frame that shows a solve's preview,
  split at the solve job's start on its thread, its first preview sent, that
  preview handled and applied on the GUI thread (``timeline``), and to the
  solve finished; each repeat also releases a stroke the previous way (the
  solve iterates on beside its first preview's texture pass, which shades in
  numpy: ``previous_release``), in alternating order, as the baseline;
- idle CPU over 2 s (process CPU time / wall time), and the same with
  pyvistaqt's default 5 Hz auto-render switched back on, as the baseline;
- that the first preview is visible: the view's pixels it changed (the solve
  held until the window drew it) against those the finished solve changed;
- window shown after launch: a separate ``appedit-viz gui`` process reports
  when its first window (the splash) is on screen.

``--release-only`` skips the launch, rebuild and idle measurements (quick A/Bs
of the release; the drags, and so the solves, are the full run's). The GUI
thread's CPU time in the longest stall is printed next to it: on a loaded
machine a stall with little of it is the thread waiting for a core, not work.
On Linux each stall is also split by the GUI thread's run-queue wait in it
(/proc/thread-self/schedstat): the time it was runnable but had no core. "Less
its wait for a core" is what remains (its own work, the GIL, the display), the
figure to compare across machine loads.
``--rebuild-only`` measures only the rebuild stalls (one stroke first), each
repeat also the previous way (``previous_rebuild``: the jobs' threads at the GUI
thread's priority, the set-up's walks by scipy and pyamg), in alternating order;
``--worker-nice N`` runs everything with the jobs' threads at niceness N (0: the
previous way) for back-to-back A/Bs of the whole run.
``--trace`` names, for each stall of at least 30 ms, the traced slices in it, the
stages the jobs reported meanwhile (timed on their own threads), and where a stack
sampler found the GUI thread (untraced work included). The
machine-speed gauge is the median of a fixed numpy workload, so numbers
from a loaded machine can be read against it.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

STEPS = 60
FEED_MS = 10  # one synthetic mouse move per 10 ms: a 100 Hz mouse
PROBE_MS = 10
LONG_STALL = 0.030  # stalls at least this long are named one by one with ``--trace``
SAMPLER = None  # a StackSampler on the GUI thread with ``--trace``
CPU_OF_STALLS: dict[str, list[tuple[float, float]]] = {}  # kind -> (in the longest, most)
RELEASE_STEPS: list[dict] = []  # ``timeline`` of each timed release
OLD_RELEASE_STEPS: list[dict] = []  # and of each release the previous way (the baseline)
LAST_MARKS: dict = {}  # the last timed release's marks
RUNQ_OF_STALLS: dict[str, list[float]] = {}  # kind -> GUI thread's run-queue wait in the longest
OWN_STALLS: dict[str, list[float]] = {}  # kind -> longest stall less its run-queue wait
WORKER_STAGES: list[tuple[float, str]] = []  # (perf_counter, "stage: message") the jobs reported


def speed_gauge(runs: int = 7) -> float:
    """Median seconds of a fixed numpy workload (a 400 x 400 matrix product, sorts)."""
    rng = np.random.default_rng(0)
    a = rng.random((400, 400))
    v = rng.random(200_000)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        a @ a
        np.sort(v)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


class LatencyProbe:
    """A 10 ms timer on the GUI thread; how late each tick comes is how long the loop stalled."""

    def __init__(self):
        from PyQt6.QtCore import QTimer

        self.timer = QTimer()
        self.timer.setInterval(PROBE_MS)
        self.timer.timeout.connect(self._tick)
        self.kind = ""  # what the next measurement is: "solve", "rebuild", ...
        self.lateness: list[float] = []
        self.worst: tuple[float, float] = (0.0, 0.0)  # (start, end) of the longest stall
        self.long: list[tuple[float, float]] = []  # (start, end) of each stall >= LONG_STALL
        # the GUI thread's CPU seconds between consecutive ticks, and in the longest stall:
        # a stall with little of it was the machine's load (the thread waited), not work
        self.cpu: list[float] = []
        self.worst_cpu = 0.0
        # the GUI thread's seconds waiting for a core (runnable, not running) in the longest
        # stall (Linux): near its length, the cores were taken; near 0, it waited for the
        # GIL (or slept), which no amount of free CPU would shorten
        self.worst_runq = 0.0
        self._schedstat = _open_schedstat()
        self._last = self._last_cpu = self._last_runq = None

    def start(self) -> None:
        self.worst_own = 0.0
        self.lateness.clear()
        self.long.clear()
        self.cpu.clear()
        self.long_runq: list[float] = []  # run-queue wait of each stall in ``long``
        # the longest stall less the run-queue wait in it: what a loaded machine does not
        # explain (work, the GIL, the display), comparable across machine loads
        self.worst_own = 0.0
        self._last, self._last_cpu = time.perf_counter(), time.thread_time()
        self._last_runq = self._runq()
        self.timer.start()

    def _runq(self) -> float:
        if self._schedstat is None:
            return 0.0
        self._schedstat.seek(0)
        return int(self._schedstat.read().split()[1]) / 1e9

    def _tick(self) -> None:
        now, cpu, runq = time.perf_counter(), time.thread_time(), self._runq()
        late = max(now - self._last - PROBE_MS / 1000, 0.0)
        if late > max(self.lateness, default=0.0):
            self.worst = (self._last, now)
            self.worst_cpu = cpu - self._last_cpu
            self.worst_runq = runq - self._last_runq
        self.worst_own = max(self.worst_own, late - (runq - self._last_runq))
        if late >= LONG_STALL:
            self.long.append((self._last, now))
            self.long_runq.append(runq - self._last_runq)
        self.lateness.append(late)
        self.cpu.append(cpu - self._last_cpu)
        self._last, self._last_cpu, self._last_runq = now, cpu, runq

    def culprits(self, top: int = 6) -> str:
        """The traced GUI-thread slices (``--trace``) that ran during the longest stall."""
        from appedit_viz.model.tracing import TRACE

        slices = sorted(TRACE.during(*self.worst), key=lambda s: -s.seconds)[:top]
        return "; ".join(f"{s.name} {s.seconds * 1000:.0f} ms (cpu {s.cpu * 1000:.0f})"
                         for s in slices) or "none traced"

    def long_stalls(self, top: int = 4) -> str:
        """Each stall >= LONG_STALL (``--trace``), one line each: its traced slices and the
        GUI thread's sampled stacks in it (which also name untraced work: paint events,
        timers, Qt's own)."""
        from appedit_viz.model.tracing import TRACE

        lines = []
        for (start, end), runq in zip(self.long, self.long_runq, strict=True):
            traced = sorted(TRACE.during(start, end), key=lambda s: -s.seconds)[:top]
            names = "; ".join(f"{s.name} {s.seconds * 1000:.0f} ms (cpu {s.cpu * 1000:.0f})"
                              for s in traced) or "none traced"
            gap = "" if SAMPLER is None else (
                f" [GIL held up to {SAMPLER.longest_gap(start, end) * 1000:.0f} ms]")
            lines.append(f"    {(end - start - PROBE_MS / 1000) * 1000:.0f} ms"
                         f" (waiting for a core {runq * 1000:.0f}; jobs in"
                         f" {worker_stages(start, end)}): {names}{gap}")
            if SAMPLER is not None:
                for seconds, cpu, stack in SAMPLER.hot_stacks(start, end, top=3, depth=5,
                                                              keep=_not_the_benchmark):
                    lines.append(f"      sampled {seconds * 1000:.0f} ms (cpu {cpu * 1000:.0f})"
                                 f" in {stack}")
        return "\n".join(lines) or "    none"

    def stop(self) -> float:
        self.timer.stop()
        CPU_OF_STALLS.setdefault(self.kind, []).append((self.worst_cpu, max(self.cpu, default=0.0)))
        RUNQ_OF_STALLS.setdefault(self.kind, []).append(self.worst_runq)
        OWN_STALLS.setdefault(self.kind, []).append(self.worst_own)
        return max(self.lateness, default=0.0)


def _open_schedstat():
    """The calling thread's scheduler statistics (Linux), or None elsewhere."""
    try:
        return open("/proc/thread-self/schedstat")  # noqa: SIM115 (read at every tick)
    except OSError:
        return None


def worker_stages(start: float, end: float) -> str:
    """The stages the jobs reported (``WORKER_STAGES``, on their threads) that were
    under way in [start, end]: the last one before ``start`` and all reported inside."""
    before = [s for t, s in WORKER_STAGES if t <= start][-1:]
    inside = [s for t, s in WORKER_STAGES if start < t <= end]
    names = list(dict.fromkeys(before + inside))
    return " > ".join(names[:4]) + (" > ..." if len(names) > 4 else "") or "none reported"


def log_worker_stages(win) -> None:
    """Every job's progress reports also go to ``WORKER_STAGES``, timed on its own thread
    (not when the GUI thread gets to them). The runner's class is patched: the timed
    releases patch and restore the instance's ``start``."""
    runner_class = type(win.controller.scheduler.runner)
    start = runner_class.start

    def logged_start(self, fn, handlers):
        def job(progress, emit_preview):
            report = progress._callback

            def logged(stage, fraction, message):
                WORKER_STAGES.append((time.perf_counter(), f"{stage}: {message[:40]}"))
                report(stage, fraction, message)
            progress._callback = logged
            return fn(progress, emit_preview)
        return start(self, job, handlers)
    runner_class.start = logged_start


def _not_the_benchmark(path: str) -> bool:
    return not path.endswith("gui.py") and not path.startswith("threading")


def wait_until(app, condition, timeout: float = 600.0) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise TimeoutError("gave up waiting")
        app.processEvents()
        time.sleep(0.002)


def spin(app, seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        app.processEvents()
        time.sleep(0.001)


COLOUR_EDIT = {"kd": {"scale": [0.2, 1.0, 3.0]}}  # the diffuse colour pushed to blue


def open_window(size: int):
    from PyQt6.QtCore import QSettings
    from PyQt6.QtWidgets import QApplication

    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.interchange import write_npz
    from appedit_viz.model.autosave import Autosave
    from appedit_viz.qt.analysis import layouts
    from appedit_viz.qt.app import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    folder = Path(tempfile.mkdtemp(prefix="appedit-gui-bench-"))
    path = folder / "patches.npz"
    write_npz(path, make_patches(size=size, seed=3, count=12))
    settings = QSettings(str(folder / "settings.ini"), QSettings.Format.IniFormat)
    win = MainWindow(settings=settings, autosave=Autosave(folder / "autosave"))
    layouts.reset_layout(win)
    win.resize(1400, 900)
    win.show()
    win.open_in_background(path, remember=False)
    wait_until(app, win.idle)
    return app, win


def drag_path(win) -> np.ndarray:
    """A zigzag across the texture in VTK display pixels."""
    disp = win.view._projection()[:, :2]
    lo, hi = disp.min(axis=0), disp.max(axis=0)
    t = np.linspace(0.0, 1.0, STEPS)
    u = 0.1 + 0.8 * np.abs(((4 * t + 1) % 2) - 1)
    return np.column_stack([lo[0] + u * (hi[0] - lo[0]),
                            lo[1] + (0.15 + 0.7 * t) * (hi[1] - lo[1])])


def to_qt(win, xy):
    from PyQt6.QtCore import QPoint

    w = win.view.plotter.interactor
    s = w.devicePixelRatioF()
    return QPoint(int(round(xy[0] / s)), int(round(w.height() - 1 - xy[1] / s)))


def fed_drag(app, win, path: np.ndarray, release: bool = True) -> float:
    """Press, moves fed by a 100 Hz timer, release; returns paint events handled per second."""
    from PyQt6.QtCore import Qt, QTimer
    from PyQt6.QtTest import QTest

    w = win.view.plotter.interactor
    handled = []
    paint = win.view._paint_at
    win.view._paint_at = lambda xy: (handled.append(time.perf_counter()), paint(xy))[1]
    pending = [to_qt(win, p) for p in path[1:]]
    feeder = QTimer()
    feeder.setInterval(FEED_MS)
    feeder.timeout.connect(lambda: pending and QTest.mouseMove(w, pending.pop(0)))
    QTest.mousePress(w, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                     to_qt(win, path[0]))
    t0 = time.perf_counter()
    feeder.start()
    wait_until(app, lambda: not pending)
    feeder.stop()
    elapsed = time.perf_counter() - t0
    if release:
        QTest.mouseRelease(w, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                           to_qt(win, path[-1]))
    win.view._paint_at = paint
    return (len(handled) - 1) / elapsed


def old_way_of_painting(win):
    """Context manager: every paint event a full re-colour and a synchronous render."""
    import contextlib

    @contextlib.contextmanager
    def patched():
        view = win.view
        saved = view._retint, view.request_render
        view._retint = lambda: False
        view.request_render = view.render_now
        try:
            yield
        finally:
            view._retint, view.request_render = saved

    return patched()


def previous_release(win):
    """Context manager: a stroke's solve the previous way, as the in-process baseline of
    the release: it iterates on while its first preview's texture pass runs (no wait for
    the frame) and the pass shades in numpy (no fused shading)."""
    import contextlib

    from appedit_viz.model import painting
    from appedit_viz.render import shading

    @contextlib.contextmanager
    def patched():
        saved = painting.FRAME_WAIT_SECONDS, shading.radiance_srgb8
        painting.FRAME_WAIT_SECONDS = 0.0
        shading.radiance_srgb8 = lambda model, params, wi, wo, intensity=1.0, exposure=1.0: (
            shading.srgb8(shading.radiance(model, params, wi, wo, intensity), exposure))
        try:
            yield
        finally:
            painting.FRAME_WAIT_SECONDS, shading.radiance_srgb8 = saved

    return patched()


def release_to_preview(app, win, path: np.ndarray, probe: LatencyProbe,
                       steps: list[dict] | None = None) -> tuple[float, float, float]:
    """Seconds from a stroke's release to the first frame rendered with a solve's result,
    the longest stall while that solve ran, and seconds from the release to the solve
    finished (and the window idle). ``steps`` gets the ``timeline``."""
    marks = timed_release(app, win, path, probe,
                          shown=lambda token: getattr(win.view, "shown_token", token + 1) > token)
    (RELEASE_STEPS if steps is None else steps).append(timeline(marks))
    LAST_MARKS.clear()
    LAST_MARKS.update(marks)
    return (marks.get("frame", float("nan")) - marks["released"], marks["stall"],
            marks["solved"] - marks["released"])


def timed_release(app, win, path: np.ndarray, probe: LatencyProbe,
                  shown: Callable[[int], bool] | None = None) -> dict:
    """Drag along ``path`` and release; the times (perf_counter) of the release, the first
    influences that arrived and the first frame rendered after them, and the longest
    stall (s) while the solve ran. ``shown(token)``: whether the view holds influences
    newer than the document's ``influence_token`` at the release (a frame counts only
    then: a texture's texels may be gathered over several event-loop turns)."""
    from PyQt6.QtCore import Qt
    from PyQt6.QtTest import QTest

    doc, view = win.doc, win.view
    w = view.plotter.interactor
    marks: dict = {}

    def on_influence(*_args) -> None:
        marks.setdefault("influence", time.perf_counter())

    doc.events.influence.connect(on_influence)
    fed_drag(app, win, path, release=False)
    token = doc.influence_token
    tag = view.plotter.render_window.AddObserver(
        "EndEvent", lambda *_: ("received" in marks or "influence" in marks)
        and (shown is None or shown(token)) and marks.setdefault("frame", time.perf_counter()))
    solves = win.controller.solve_count
    runner = win.controller.scheduler.runner
    runner.start = _marking_start(runner.start, marks)  # solves started after the release
    probe.kind = "solve"
    probe.start()
    marks["released"] = time.perf_counter()
    try:
        QTest.mouseRelease(w, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                           to_qt(win, path[-1]))
        wait_until(app, lambda: win.controller.solve_count > solves and win.idle())
        marks["solved"] = time.perf_counter()
    finally:
        del runner.start  # the class's own again
    marks["stall"] = probe.stop()
    wait_until(app, lambda: "frame" in marks, timeout=30.0)  # a paced frame may be due
    view.plotter.render_window.RemoveObserver(tag)
    doc.events.influence.disconnect(on_influence)
    return marks


def split_on_gui_thread(win):
    """Context manager: a new graph's split texel units and their first shading made on
    the GUI thread at the first refresh that needs them (the previous way), not in a
    worker: the in-process baseline of the rebuild stall."""
    import contextlib

    from appedit_viz.render.texel_shading import ShownEdits, split_shader

    @contextlib.contextmanager
    def patched():
        view = win.view

        def split_now() -> bool:
            red = view._split_wanted()
            if red is not None:
                view._refined = (red, split_shader(view.texel_shader, red.node_of,
                                                   view.geometry.samples,
                                                   ShownEdits.of(view.doc)))
            return False

        view._awaiting_split = split_now
        try:
            yield
        finally:
            del view._awaiting_split

    return patched()


def rebuild_stalls(app, win, probe: LatencyProbe, alphas: tuple[float, float], k: int
                   ) -> tuple[float, float]:
    """Rebuild stalls (the worker's split, the previous way) at two new alphas, in an
    order that alternates with ``k`` so that neither way always gets the larger alpha."""
    first, second = alphas if k % 2 == 0 else alphas[::-1]
    probe.kind = "rebuild"
    new = rebuild_stall(app, win, probe, first)
    if SAMPLER is not None:
        print(f"rebuild stall {new * 1000:.0f} ms (split in a worker): {probe.culprits()}")
        print(probe.long_stalls())
    probe.kind = "rebuild, split on the GUI thread"
    with split_on_gui_thread(win):
        old = rebuild_stall(app, win, probe, second)
    return new, old


def _marking_start(start, marks: dict):
    """The runner's ``start`` with time marks: the first job's start on its thread
    ("job"), its first preview sent ("emitted") and handled on the GUI thread
    ("received"). A job that sends no preview leaves the last two unset."""
    def marked_start(fn, handlers):
        def job(progress, emit_preview):
            marks.setdefault("job", time.perf_counter())

            def emit(payload) -> None:
                marks.setdefault("emitted", time.perf_counter())
                emit_preview(payload)
            return fn(progress, emit)

        show = handlers.preview

        def preview(payload) -> None:
            marks.setdefault("received", time.perf_counter())
            show(payload)
        handlers.preview = preview
        return start(job, handlers)
    return marked_start


def slices_between(first: str, last: str, top: int = 6) -> str:
    """The traced GUI-thread slices between two marks of the last timed release
    (``--trace``)."""
    from appedit_viz.model.tracing import TRACE

    marks = LAST_MARKS
    if first not in marks or last not in marks:
        return f"no {first} or {last} mark"
    slices = TRACE.during(marks[first], marks[last])
    return "; ".join(f"{s.name} {s.seconds * 1000:.0f} ms" for s in slices[:top]) or "none traced"


def slice_timeline(first: str, last: str) -> str:
    """Every traced top-level GUI-thread slice between two marks of the last timed
    release (``--trace``), as "+offset name ms" from the first mark, and the share of
    the interval they cover (the rest is untraced work and waiting)."""
    from appedit_viz.model.tracing import TRACE

    marks = LAST_MARKS
    if first not in marks or last not in marks:
        return f"no {first} or {last} mark"
    t0, t1 = marks[first], marks[last]
    slices = [s for s in TRACE.during(t0, t1) if s.depth == 0]
    busy = sum(s.seconds for s in slices)
    rows = " ".join(f"+{(s.start - t0) * 1000:.0f} {s.name} {s.seconds * 1000:.0f}"
                    f" (cpu {s.cpu * 1000:.0f});"
                    for s in slices)
    return f"{busy * 1000:.0f} of {(t1 - t0) * 1000:.0f} ms traced: {rows}"


def timeline(marks: dict) -> dict:
    """Milliseconds of each step from release to the first preview frame (nan if a
    step did not happen): release -> job start -> preview emitted -> received ->
    applied (influences set) -> frame."""
    steps = ("released", "job", "emitted", "received", "influence", "frame")
    nan = float("nan")
    return {f"{a}->{b}": (marks.get(b, nan) - marks.get(a, nan)) * 1000
            for a, b in zip(steps, steps[1:], strict=False)}


def view_pixels(win) -> np.ndarray:
    """The model view as last drawn, (h, w, 3) uint8, without the brush."""
    import vtk
    from vtkmodules.util.numpy_support import vtk_to_numpy

    win.view.brush.hide()
    win.view.render_now()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win.view.plotter.render_window)
    grab.ReadFrontBufferOff()
    grab.SetInputBufferTypeToRGB()
    grab.Update()
    out = grab.GetOutput()
    w, h, _ = out.GetDimensions()
    return vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, -1)[:, :, :3].copy()


def first_preview_pixels(app, win, path: np.ndarray) -> tuple[int, int]:
    """Pixels of the model view that a stroke's first preview changed, and those its
    finished solve changed, against the view just before the release (a constraint
    with a colour edit). The solve is held right after sending its first preview until
    the window has drawn it, so what is grabbed is that preview."""
    import threading

    from PyQt6.QtCore import Qt
    from PyQt6.QtTest import QTest

    doc = win.doc
    doc.add_constraint(edits=COLOUR_EDIT)
    wait_until(app, win.idle)
    fed_drag(app, win, path, release=False)
    spin(app, 0.3)
    before = view_pixels(win)
    sent, resume = threading.Event(), threading.Event()
    runner = win.controller.scheduler.runner
    start = runner.start

    def held_start(fn, handlers):
        def job(progress, emit_preview):
            def emit(payload) -> None:
                emit_preview(payload)
                if not sent.is_set():
                    sent.set()
                    resume.wait(60)
            return fn(progress, emit)
        return start(job, handlers)

    shown: list[bool] = []
    doc.events.influence.connect(shown.append)
    runner.start = held_start
    solves = win.controller.solve_count
    try:
        QTest.mouseRelease(win.view.plotter.interactor, Qt.MouseButton.LeftButton,
                           Qt.KeyboardModifier.NoModifier, to_qt(win, path[-1]))
        wait_until(app, lambda: shown, timeout=60.0)
        spin(app, 0.05)
        # its re-shade (sliced, or in a worker) and frame
        wait_until(app, lambda: not win.view.shading_pending(), timeout=60.0)
        spin(app, 0.1)
        first = view_pixels(win)
    finally:
        resume.set()
        del runner.start
    wait_until(app, lambda: win.controller.solve_count > solves and win.idle())
    final = view_pixels(win)
    doc.events.influence.disconnect(shown.append)

    def changed(a: np.ndarray, b: np.ndarray) -> int:
        return int((np.abs(a.astype(np.int16) - b).max(axis=2) > 8).sum())

    return (changed(before, first) if shown and not shown[0] else 0), changed(before, final)


def rebuild_stall(app, win, probe: LatencyProbe, alpha: float) -> float:
    """The longest stall while the graph is rebuilt (a new alpha) and re-solved."""
    from appedit_viz.qt.analysis.docks import analysis_context

    ctx = analysis_context(win)
    g = ctx.params.graph
    # the previous solve's last refresh and frame may still be queued: not the rebuild's
    wait_until(app, lambda: win.idle() and not win.view.shading_pending())
    spin(app, 0.2)
    probe.start()
    ctx.set_graph(alpha, g.neighbors, g.transfer)
    spin(app, 0.05)
    # the view's re-shade and gather of the new graph's units, in slices, count too
    wait_until(app, lambda: win.idle() and not win.view.shading_pending())
    return probe.stop()


def idle_cpu(app, seconds: float = 2.0) -> float:
    """The process's CPU share while the event loop idles (``--trace``'s stack sampler
    is paused meanwhile: it is the benchmark's cost, not the application's)."""
    if SAMPLER is not None:
        SAMPLER.stop()
    from PyQt6.QtCore import QEventLoop, QTimer

    try:
        spin(app, 0.3)
        c0, t0 = time.process_time(), time.perf_counter()
        # the application's own way of idling: an event loop that sleeps until an event
        # (a loop of processEvents and sleeps would measure its own polling)
        loop = QEventLoop()
        QTimer.singleShot(int(seconds * 1000), loop.quit)
        loop.exec()
        return (time.process_time() - c0) / (time.perf_counter() - t0)
    finally:
        if SAMPLER is not None:
            SAMPLER.start()


def window_shown_seconds() -> float:
    """Launch to the first window on screen, in a separate process."""
    env = dict(os.environ, APPEDIT_VIZ_REPORT_SHOWN="1")
    out = Path(tempfile.mkdtemp()) / "shot.png"
    exe = Path(sys.executable).with_name("appedit-viz")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "appedit_viz.cli"]
    start = time.time()
    proc = subprocess.run([*cmd, "gui", "--screenshot", str(out)], env=env,
                          capture_output=True, text=True, timeout=600)
    for line in proc.stderr.splitlines():
        if line.startswith("APPEDIT_VIZ_REPORT_SHOWN"):
            return float(line.split()[1]) - start
    raise RuntimeError(f"no window reported: {proc.stderr[-500:]}")


def print_release_trace(label: str, preview: float, stall: float, steps: dict,
                        probe: LatencyProbe) -> None:
    """The last release's steps, its solve's stalls and the traced slices between steps."""
    text = ", ".join(f"{name} {ms:.0f}" for name, ms in steps.items())
    print(f"{label}release -> first preview {preview * 1000:.0f} ms ({text} ms)")
    print(f"solve stall {stall * 1000:.0f} ms: {probe.culprits()}")
    print(probe.long_stalls())
    print(f"  released -> job: {slices_between('released', 'job')}")
    print(f"  job -> emitted: {slices_between('job', 'emitted')}")
    print(f"  preview applied -> frame: {slice_timeline('influence', 'frame')}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=490, help="texels a side (490: 240k)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--trace", action="store_true",
                        help="name the traced GUI-thread slices behind each longest stall")
    parser.add_argument("--release-only", action="store_true",
                        help="skip the launch, graph-rebuild and idle measurements (the "
                             "strokes, and so the solves, are the full run's while alpha is 0)")
    parser.add_argument("--rebuild-only", action="store_true",
                        help="only the graph-rebuild stalls, after one stroke (quick A/Bs)")
    parser.add_argument("--headless-rebuild", action="store_true",
                        help="no window: per stage of a rebuild in a worker thread, the "
                             "longest stall of a ticking main thread (GIL holders)")
    parser.add_argument("--worker-nice", type=int, default=None,
                        help="niceness of the jobs' threads (default: the application's, "
                             "threads.WORKER_NICE; 0: as the GUI thread, the previous way)")
    args = parser.parse_args(argv)
    if args.worker_nice is not None:
        from appedit_viz.core import threads

        threads.WORKER_NICE = args.worker_nice
    if args.headless_rebuild:
        return headless_rebuild(args)
    if args.rebuild_only:
        return rebuild_only(args)
    if args.trace:
        _start_sampler()
    full = not args.release_only
    gauge0 = speed_gauge()
    shown = [window_shown_seconds() for _ in range(args.repeats)] if full else []
    app, win = open_window(args.size)
    log_worker_stages(win)
    n = win.doc.n_samples
    probe = LatencyProbe()
    path = drag_path(win)
    win.view.set_radius(12.0)
    rates, old_rates, previews, solve_stalls, rebuilds, old_rebuilds = [], [], [], [], [], []
    old_previews, old_solved, new_solved = [], [], []
    for k in range(args.repeats):
        win.doc.add_constraint()
        rates.append(fed_drag(app, win, path + [0, 4 * k]))
        wait_until(app, win.idle)
        with old_way_of_painting(win):
            win.doc.add_constraint()
            old_rates.append(fed_drag(app, win, path + [0, 4 * k + 2]))
        wait_until(app, win.idle)
        for baseline in (k % 2 == 1, k % 2 == 0):  # alternating which goes first
            win.doc.add_constraint(edits=COLOUR_EDIT)  # a preview that changes what is seen
            if baseline:
                with previous_release(win):
                    preview, stall, solved = release_to_preview(
                        app, win, path - [0, 4 * k + 6], probe, OLD_RELEASE_STEPS)
                old_previews.append(preview)
                old_solved.append(solved)
            else:
                preview, stall, solved = release_to_preview(app, win, path - [0, 4 * k + 6],
                                                            probe)
                previews.append(preview)
                solve_stalls.append(stall)
                new_solved.append(solved)
            if args.trace:
                print_release_trace("previous way: " if baseline else "", preview, stall,
                                    (OLD_RELEASE_STEPS if baseline else RELEASE_STEPS)[-1],
                                    probe)
            wait_until(app, win.idle)
        if full:
            new, old = rebuild_stalls(app, win, probe,
                                      (0.05 * (2 * k + 1), 0.05 * (2 * k + 2)), k)
            rebuilds.append(new)
            old_rebuilds.append(old)
            if args.trace:  # the culprits of the last one (the previous way)
                print(f"rebuild stall {new * 1000:.0f} ms (previous way {old * 1000:.0f} ms): "
                      f"{probe.culprits()}")
    first_px, final_px = first_preview_pixels(app, win, path - [0, 40])
    idle, idle_auto = [], []
    if full:
        idle = [idle_cpu(app) for _ in range(args.repeats)]
        plotters = _plotters(win)
        for p in plotters:  # pyvistaqt's default, auto_update=5.0: a render every 200 ms
            p.render_timer.timeout.connect(p._auto_render)
            p.render_timer.start(200)
        idle_auto = [idle_cpu(app) for _ in range(args.repeats)]
        for p in plotters:
            p.render_timer.stop()
            p.render_timer.timeout.disconnect(p._auto_render)
    gauge1 = speed_gauge()
    med = statistics.median
    steps = {name: med(t[name] for t in RELEASE_STEPS) for name in RELEASE_STEPS[0]}
    old_steps = {name: med(t[name] for t in OLD_RELEASE_STEPS) for name in steps}
    rows = [
        ("samples", f"{n}", ""),
        ("longest stall during a solve", f"{med(solve_stalls) * 1000:.0f} ms", "< 100 ms"),
        ("stroke release to first preview frame", f"{med(previews) * 1000:.0f} ms",
         f"< 300 ms; previous way {med(old_previews) * 1000:.0f} ms "
         f"({med(previews) / med(old_previews):.2f} x)"),
        *[(f"  {name}", f"{ms:.0f} ms", f"previous way {old_steps[name]:.0f} ms")
          for name, ms in steps.items()],
        ("stroke release to solve finished (window idle)", f"{med(new_solved) * 1000:.0f} ms",
         f"previous way {med(old_solved) * 1000:.0f} ms "
         f"({med(new_solved) / med(old_solved):.2f} x)"),
    ]
    rows[2:2] = [("paint events handled per second (100 Hz feed)", f"{med(rates):.1f}",
                  f">= 20; old way {med(old_rates):.1f} ({med(rates) / med(old_rates):.1f} x)")]
    if full:
        rows[2:2] = [("longest stall during a graph rebuild", f"{med(rebuilds) * 1000:.0f} ms",
                      f"< 100 ms; split on the GUI thread {med(old_rebuilds) * 1000:.0f} ms "
                      f"({med(rebuilds) / med(old_rebuilds):.2f} x)")]
        rows += [
            ("idle CPU (share of a core)", f"{med(idle) * 100:.2f} %",
             f"< 2 %; with auto-render {med(idle_auto) * 100:.1f} %"),
            ("window shown after launch", f"{med(shown):.2f} s", "< 1 s"),
        ]
    for kind in ("solve", "rebuild"):
        if kind in CPU_OF_STALLS:
            worst, most = zip(*CPU_OF_STALLS[kind], strict=True)
            rows.append((f"GUI-thread CPU in the longest {kind} stall",
                         f"{med(worst) * 1000:.0f} ms",
                         f"most between two probe ticks {med(most) * 1000:.0f} ms"))
            rows.append((f"  longest {kind} stall less its wait for a core",
                         f"{med(OWN_STALLS[kind]) * 1000:.0f} ms",
                         f"waiting for a core in the longest "
                         f"{med(RUNQ_OF_STALLS[kind]) * 1000:.0f} ms"))
    rows.append(("view pixels a stroke's first preview changed", f"{first_px}",
                 f"> 0; the finished solve {final_px}"))
    rows.append(("machine gauge (numpy workload, start / end)",
                 f"{gauge0 * 1000:.1f} / {gauge1 * 1000:.1f} ms", ""))
    print(f"GUI benchmark, medians of {args.repeats} (patches demo {args.size} x {args.size})")
    for name, value, target in rows:
        print(f"  {name:48s} {value:>14s}   {target}")
    win.controller.cancel_all()
    win.controller.wait()
    win.close()
    return 0


def rebuild_only(args) -> int:
    """``--rebuild-only``: one painted constraint, then the rebuild stalls of each repeat."""
    if args.trace:
        _start_sampler()
    gauge0 = speed_gauge()
    app, win = open_window(args.size)
    log_worker_stages(win)
    probe = LatencyProbe()
    win.view.set_radius(12.0)
    win.doc.add_constraint(edits=COLOUR_EDIT)
    fed_drag(app, win, drag_path(win))
    wait_until(app, lambda: win.controller.solve_count > 0 and win.idle())
    rebuilds, old_rebuilds = [], []
    for k in range(args.repeats):
        alphas = (0.05 * (2 * k + 1), 0.05 * (2 * k + 2))
        for baseline in (k % 2 == 1, k % 2 == 0):  # alternating which goes first
            probe.kind = "rebuild, previous way" if baseline else "rebuild"
            with previous_rebuild() if baseline else contextlib.nullcontext():
                stall = rebuild_stall(app, win, probe, alphas[baseline])
            (old_rebuilds if baseline else rebuilds).append(stall)
            if args.trace:
                print(f"{probe.kind} stall {stall * 1000:.0f} ms: {probe.culprits()}")
                print(probe.long_stalls())
    gauge1 = speed_gauge()
    med = statistics.median
    print(f"GUI benchmark (rebuild only), medians of {args.repeats} "
          f"(patches demo {args.size} x {args.size}, {win.doc.n_samples} samples)")
    print(f"  longest stall during a graph rebuild  {med(rebuilds) * 1000:6.0f} ms   "
          f"previous way {med(old_rebuilds) * 1000:.0f} ms "
          f"({med(rebuilds) / med(old_rebuilds):.2f} x); each (new/previous): "
          + ", ".join(f"{a * 1000:.0f}/{b * 1000:.0f}" for a, b in zip(rebuilds, old_rebuilds,
                                                                       strict=True)))
    _print_stall_cpu()
    print(f"  machine gauge (numpy workload, start / end) {gauge0 * 1000:.1f} / "
          f"{gauge1 * 1000:.1f} ms")
    win.controller.cancel_all()
    win.controller.wait()
    win.close()
    return 0


def previous_rebuild():
    """Context manager: a rebuild the previous way, as the in-process baseline of
    ``--rebuild-only``: the jobs' threads at the GUI thread's priority, and the graph
    set-up's walks by scipy and pyamg (which hold the GIL throughout)."""
    from pyamg.aggregation.aggregate import standard_aggregation
    from pyamg.strength import symmetric_strength_of_connection
    from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee

    from appedit_viz.core import graph, threads
    from appedit_viz.core.solvers import multigrid

    def scipy_components(symmetric):
        n_comp, labels = connected_components(symmetric, directed=True, connection="strong")
        if n_comp > 1:
            _, first = np.unique(labels, return_index=True)
            rank = np.empty(n_comp, dtype=labels.dtype)
            rank[np.argsort(first)] = np.arange(n_comp, dtype=labels.dtype)
            labels = rank[labels]
        return int(n_comp), labels

    previous = {
        (threads, "WORKER_NICE"): 0,
        (graph, "component_labels"): scipy_components,
        (multigrid, "reverse_cuthill_mckee"):
            lambda a: reverse_cuthill_mckee(a, symmetric_mode=True),
        (multigrid, "aggregation"):
            lambda a: standard_aggregation(symmetric_strength_of_connection(a, 0.0))[0],
    }

    @contextlib.contextmanager
    def patched():
        saved = {key: getattr(*key) for key in previous}
        for (module, name), value in previous.items():
            setattr(module, name, value)
        try:
            yield
        finally:
            for (module, name), value in saved.items():
                setattr(module, name, value)

    return patched()


def headless_rebuild(args) -> int:
    """``--headless-rebuild``: no window, no display. The document's graph and solver
    set-up (``Propagator.prepare``) rebuilt at new alphas in a job thread (niceness as
    a ``Worker``'s), new way and previous way (``previous_rebuild``) alternating, while
    the main thread ticks every 2 ms; per stage the jobs reported, the longest tick gap
    less the main thread's run-queue wait in it: the GIL held by the job (or memory
    stalls), not the machine's load."""
    import threading
    from dataclasses import replace

    from appedit_builtins.demos.patches import make_patches
    from appedit_viz.core.interchange import write_npz
    from appedit_viz.core.threads import lower_thread_priority
    from appedit_viz.model.session import open_source

    gauge0 = speed_gauge()
    path = Path(tempfile.mkdtemp(prefix="appedit-rebuild-")) / "patches.npz"
    write_npz(path, make_patches(size=args.size, seed=3, count=12))
    doc = open_source(str(path))
    prop = doc.propagator
    prop.prepare()
    schedstat = _open_schedstat()

    def runq() -> float:
        if schedstat is None:
            return 0.0
        schedstat.seek(0)
        return int(schedstat.read().split()[1]) / 1e9

    results: dict[str, list[dict[str, float]]] = {"new": [], "previous": []}
    for k in range(args.repeats):
        alphas = (0.05 * (2 * k + 1), 0.05 * (2 * k + 2))
        for baseline in (k % 2 == 1, k % 2 == 0):
            stage = ["start"]
            g = prop.settings.graph
            prop.settings = replace(prop.settings,
                                    graph=replace(g, alpha=round(alphas[baseline], 4)))

            def job(stage=stage):
                lower_thread_priority()
                prop.prepare(lambda s, _f, m, stage=stage: stage.__setitem__(0, s))

            worst: dict[str, float] = {}
            with previous_rebuild() if baseline else contextlib.nullcontext():
                thread = threading.Thread(target=job)
                last, last_q = time.perf_counter(), runq()
                thread.start()
                while thread.is_alive():
                    time.sleep(0.002)
                    now, q = time.perf_counter(), runq()
                    own = now - last - 0.002 - (q - last_q)
                    worst[stage[0]] = max(worst.get(stage[0], 0.0), own)
                    last, last_q = now, q
                thread.join()
            results["previous" if baseline else "new"].append(worst)
    med = statistics.median
    print(f"headless rebuild, medians of {args.repeats} ({doc.n_samples} samples): longest "
          "main-thread stall less its wait for a core, per stage the job reported (ms)")
    stages = list(dict.fromkeys(s for way in results.values() for r in way for s in r))
    for name in stages:
        new = med(r.get(name, 0.0) for r in results["new"]) * 1000
        old = med(r.get(name, 0.0) for r in results["previous"]) * 1000
        print(f"  {name:20s} {new:7.1f}   previous way {old:7.1f}")
    for way, runs in results.items():
        print(f"  any stage, {way:8s} {med(max(r.values()) for r in runs) * 1000:7.1f}  (each: "
              + ", ".join(f"{max(r.values()) * 1000:.0f}" for r in runs) + ")")
    print(f"  machine gauge (numpy workload, start / end) {gauge0 * 1000:.1f} / "
          f"{speed_gauge() * 1000:.1f} ms")
    return 0


def _start_sampler() -> None:
    from appedit_viz.model.tracing import TRACE, StackSampler

    global SAMPLER
    TRACE.enable(0.0, record_from=0.0005)
    SAMPLER = StackSampler()
    SAMPLER.start()


def _print_stall_cpu() -> None:
    med = statistics.median
    for kind in CPU_OF_STALLS:
        worst, _most = zip(*CPU_OF_STALLS[kind], strict=True)
        print(f"  {kind}: GUI-thread CPU in the longest stall {med(worst) * 1000:.0f} ms, "
              f"waiting for a core {med(RUNQ_OF_STALLS[kind]) * 1000:.0f} ms; longest stall "
              f"less its wait for a core {med(OWN_STALLS[kind]) * 1000:.0f} ms (each: "
              + ", ".join(f"{s * 1000:.0f}" for s in OWN_STALLS[kind]) + ")")


def _plotters(win):
    from appedit_viz.qt.analysis.influence_view import InfluenceView

    return [win.view.plotter, *[v.plotter for v in win.findChildren(InfluenceView)]]


if __name__ == "__main__":
    sys.exit(main())
