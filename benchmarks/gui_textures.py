"""Texture sets in the real window: open -> paintable, stroke -> first preview, stalls, idle.

Run under a display (Xvfb)::

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/gui_textures.py \\
        --sets ambientcg_metal030 materialx_wood_2k 4k --repeats 3

Set names are folders of ``../shared/data``, paths to texture-map folders, or
``4k`` (the MaterialX wood 2K set resampled bicubic to 4096 x 4096, made by
``benchmarks.texture_sets.make_4k``). Each repeat opens the set in the real
``MainWindow`` the way the user does (``open_in_background``: File > Open, a
drop, the command line) and measures:

- open -> shown: from the call to the first rendered frame whose view holds
  the document's texture;
- open -> paintable: from the call until a stroke would be accepted *and* a
  solve can run: the document is bound to the view, its texture was rendered,
  the graph and the solver set-up are ready and no job runs (``win.idle()``);
  it is then checked that the view's pixels show the texture (not a uniform
  image) and, after the stroke, that pixels under the stroke changed;
- stroke -> first preview: a 60-step drag fed at 100 Hz into a constraint
  that halves the colour, then the release; from the release to the first
  frame rendered after a solve's (preview or final) influences arrived, and
  the longest GUI-thread stall while that solve ran;
- the longest stall while the graph is rebuilt (a new alpha) and re-solved (sets up
  to 1.1 M texels: issue 18's targets are at 1K), with the split texel units made
  in a worker and, in brackets, on the GUI thread (the in-process baseline);
- the longest stall while the light is dragged (Shift + drag, 30 moves at 100 Hz)
  until the view is idle again, with the GUI thread's CPU in it;
- idle CPU over 2 s once everything is done.

Medians over the repeats (the first open, which also pays one-off imports and
kernel compilation, is reported separately), with the machine-speed gauge of
``benchmarks.gui`` at start and end and the process CPU seconds of the open.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: the repository root holds ``benchmarks``
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.gui import (  # noqa: E402
    LAST_MARKS,
    LatencyProbe,
    idle_cpu,
    rebuild_stalls,
    slice_timeline,
    speed_gauge,
    spin,
    timed_release,
    wait_until,
)
from benchmarks.texture_sets import SHARED, make_4k  # noqa: E402

# issue 15: texels (millions, rounded) -> (open -> paintable s, stroke -> preview s)
TARGETS = {1: (8.0, 0.15), 4: (15.0, 0.2), 17: (45.0, 0.3)}
STALL_TARGET, IDLE_TARGET = 0.1, 0.02  # issue 18, on a 1K set
STEPS = 60
REBUILD_MAX_TEXELS = 1_100_000  # the rebuild stall is measured up to 1K sets
TRACE_RELEASES = False  # --trace: print the GUI-thread slices from preview to frame


def resolve_set(name: str, made: Path) -> Path:
    """A texture-map folder for ``name``: ``4k``, a folder of ``../shared/data``, or a path."""
    if name == "4k":
        return make_4k(SHARED / "materialx_wood_2k", made / "wood_4k")
    path = Path(name)
    return path if path.is_dir() else SHARED / name


@dataclass
class OpenTimes:
    shown: float = float("nan")  # open call -> first frame with the texture
    paintable: float = float("nan")  # open call -> idle with the graph ready
    cpu: float = 0.0  # process CPU seconds over the open
    stall: float = 0.0  # longest GUI-thread stall while opening
    marks: dict = field(default_factory=dict)


def make_window(folder: Path):
    from PyQt6.QtCore import QSettings
    from PyQt6.QtWidgets import QApplication

    from appedit_viz.model.autosave import Autosave
    from appedit_viz.qt.analysis import layouts
    from appedit_viz.qt.app import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    settings = QSettings(str(folder / "settings.ini"), QSettings.Format.IniFormat)
    win = MainWindow(settings=settings, autosave=Autosave(folder / "autosave"))
    layouts.reset_layout(win)
    win.resize(1400, 900)
    win.show()
    spin(app, 0.3)
    return app, win


def open_set(app, win, folder: Path, probe: LatencyProbe) -> OpenTimes:
    """Open ``folder`` the user's way and time it until paintable."""
    times = OpenTimes()
    bound: dict = {}

    def on_document(doc) -> None:
        bound["doc"] = doc
        times.marks["document bound"] = time.perf_counter() - t0

    def on_frame(*_args) -> None:
        if "doc" in bound and "shown" not in bound and win.view.doc is bound["doc"]:
            bound["shown"] = time.perf_counter()

    win.document_changed.connect(on_document)
    tag = win.view.plotter.render_window.AddObserver("EndEvent", on_frame)
    c0 = time.process_time()
    probe.start()
    t0 = time.perf_counter()
    win.open_in_background(folder, remember=False)
    wait_until(app, lambda: "doc" in bound and "shown" in bound and win.idle())
    times.paintable = time.perf_counter() - t0
    times.shown = bound["shown"] - t0
    times.stall = probe.stop()
    times.cpu = time.process_time() - c0
    timings = win.doc.propagator.timings
    times.marks.update({k: v for k, v in timings.items()})
    win.view.plotter.render_window.RemoveObserver(tag)
    win.document_changed.disconnect(on_document)
    return times


def view_image(win) -> np.ndarray:
    """The model view's pixels as rendered (h, w, 3) uint8, rows top to bottom, no brush."""
    import vtk
    from vtkmodules.util.numpy_support import vtk_to_numpy

    view = win.view
    view.brush.hide()
    view.render_now()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(view.plotter.render_window)
    grab.ReadFrontBufferOff()
    grab.SetInputBufferTypeToRGB()
    grab.Update()
    out = grab.GetOutput()
    w, h, _ = out.GetDimensions()
    img = vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, -1)[:, :, :3]
    return img[::-1].copy()


def corners(win) -> np.ndarray:
    """Display pixels (x, y) of the texture's four corner texels."""
    rows, cols = win.view.geometry.grid_shape
    texels = np.array([0, cols - 1, (rows - 1) * cols, rows * cols - 1])
    return win.view._grid_picker().display_of(texels)[:, :2]


def texture_region(win) -> tuple[slice, slice]:
    """The rows and columns of the view image covered by the texture plane."""
    disp = corners(win)
    h = win.view.plotter.render_window.GetSize()[1]
    x0, x1 = int(np.ceil(disp[:, 0].min())), int(np.floor(disp[:, 0].max()))
    y0, y1 = int(np.ceil(disp[:, 1].min())), int(np.floor(disp[:, 1].max()))
    return slice(max(h - 1 - y1, 0), h - y0), slice(max(x0, 0), x1 + 1)


def shows_texture(win) -> float:
    """Standard deviation of the view's pixels over the plane (0: a uniform picture)."""
    rows, cols = texture_region(win)
    return float(view_image(win)[rows, cols].astype(float).std())


def stroke_path(win, k: int) -> np.ndarray:
    """A horizontal zigzag over the upper-left quarter of the texture (display pixels);
    each repeat ``k`` a little lower so strokes of different repeats do not overlap."""
    disp = corners(win)
    lo, hi = disp.min(axis=0), disp.max(axis=0)
    t = np.linspace(0.0, 1.0, STEPS)
    u = 0.1 + 0.3 * np.abs(((2 * t + 1) % 2) - 1)
    v = 0.85 - 0.12 * k - 0.06 * t
    return np.column_stack([lo[0] + u * (hi[0] - lo[0]), lo[1] + v * (hi[1] - lo[1])])


def colour_edit(doc) -> dict:
    """Halve the colour group (kd, or base_color for a metallic-roughness set)."""
    group = "kd" if "kd" in doc.model.groups else "base_color"
    return {group: {"scale": [0.5, 0.5, 0.5]}}


def stroke_to_preview(app, win, path: np.ndarray, probe: LatencyProbe
                      ) -> tuple[float, float, float, float]:
    """(release -> first frame with a solve's influences, release -> the first influences
    (the solve's share), stall during the solve, mean pixel change under the stroke)."""
    doc = win.doc
    before = view_image(win)
    doc.add_constraint(edits=colour_edit(doc))
    marks = timed_release(app, win, path, probe,
                          shown=lambda token: getattr(win.view, "shown_token", token + 1) > token)
    LAST_MARKS.clear()
    LAST_MARKS.update(marks)
    if TRACE_RELEASES:
        print(f"  release -> first preview {(marks['frame'] - marks['released']) * 1000:.0f} ms;"
              f" preview applied -> frame: {slice_timeline('influence', 'frame')}",
              file=sys.stderr)
        print(f"  texture passes: {pass_timeline(win, marks)}", file=sys.stderr)
        print(f"  the solve's frame waits: {wait_timeline(marks)}", file=sys.stderr)
    after = view_image(win)
    h = before.shape[0]
    x, y = path[len(path) // 2]
    r = 3
    row, col = int(h - 1 - y), int(x)
    block = np.s_[row - r: row + r + 1, col - r: col + r + 1]
    change = float(np.abs(after[block].astype(float) - before[block].astype(float)).mean())
    released = marks["released"]
    return marks["frame"] - released, marks["influence"] - released, marks["stall"], change


def light_drag(app, win, probe: LatencyProbe, steps: int = 30) -> tuple[float, float]:
    """Shift + drag the light across the view, moves fed at 100 Hz, until the view is idle
    again: (the longest GUI-thread stall s, the GUI thread's CPU s in it)."""
    from PyQt6.QtCore import QPoint, Qt, QTimer
    from PyQt6.QtTest import QTest

    w = win.view.plotter.interactor
    x0, y0 = w.width() // 2, w.height() // 2
    pending = [QPoint(x0 + 4 * i, y0 + 2 * i) for i in range(1, steps + 1)]
    feeder = QTimer()
    feeder.setInterval(10)
    feeder.timeout.connect(lambda: pending and QTest.mouseMove(w, pending.pop(0)))
    probe.kind = "light"
    probe.start()
    QTest.mousePress(w, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ShiftModifier,
                     QPoint(x0, y0))
    feeder.start()
    wait_until(app, lambda: not pending)
    feeder.stop()
    QTest.mouseRelease(w, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ShiftModifier,
                       QPoint(x0 + 4 * steps, y0 + 2 * steps))
    try:
        wait_until(app, lambda: win.idle() and not win.view.shading_pending(), timeout=30.0)
    except TimeoutError:  # still busy: the stall so far is reported
        print("light drag: the view was still busy after 30 s", file=sys.stderr)
    spin(app, 0.2)
    stall = probe.stop()
    return stall, probe.worst_cpu


def pass_timeline(win, marks: dict) -> str:
    """The model view's texture passes finished between the release and the first
    preview's frame: when (ms after the release), units queued / changed, texels
    written and each stage's ms in the worker."""
    t0, t1 = marks["released"], marks.get("frame", float("inf"))
    rows = []
    for at, units, done in win.view.pass_log:
        if t0 <= at <= t1 + 0.001:
            changed = np.empty(0, dtype=np.int64) if done.changed is None else done.changed
            sizes = np.bincount(done.shader.units.unit_of, minlength=done.shader.units.n_units)
            stages = dict(done.stages)
            started = stages.pop("started", done.created)
            cpu = stages.pop("cpu", float("nan"))
            system = stages.pop("system", float("nan"))
            faults = stages.pop("faults", 0)
            threads = stages.pop("threads", 1)
            per_stage = {k: stages.pop(k) for k in list(stages) if k.endswith(" faults")}
            spans = " ".join(f"{k} {v * 1000:.0f}" for k, v in stages.items())
            spans += " ms; page faults " + " ".join(f"{k[:-7]} {v:,}"
                                                    for k, v in per_stage.items())
            rows.append(f"begun +{(done.created - t0) * 1000:.0f} ran +{(started - t0) * 1000:.0f}"
                        f" done +{(at - t0) * 1000:.0f}: units {units:,} changed {len(changed):,}"
                        f" ({int(sizes[changed].sum()):,} texels) written"
                        f" {done.written:,} ({spans}; on {threads:.0f} thread(s), their cpu"
                        f" {cpu * 1000:.0f} ms, of it"
                        f" system {system * 1000:.0f} ms, {faults:,} page faults)")
    return "; ".join(rows) or "none"


FRAME_WAITS: list[tuple[float, float, bool]] = []  # (began, ended, drawn) of the solve's waits


def record_frame_waits() -> None:
    """Keep when each solve waited for its first preview's frame and whether it was drawn
    (``model.painting.wait_until_drawn``), for the trace."""
    from appedit_viz.model import painting

    wait = painting.wait_until_drawn

    def recorded(*args, **kwargs) -> bool:
        began = time.perf_counter()
        drawn = wait(*args, **kwargs)
        FRAME_WAITS.append((began, time.perf_counter(), drawn))
        return drawn

    painting.wait_until_drawn = recorded


def wait_timeline(marks: dict) -> str:
    t0 = marks["released"]
    return "; ".join(f"+{(a - t0) * 1000:.0f} to +{(b - t0) * 1000:.0f} ms"
                     f" ({'drawn' if d else 'not drawn'})"
                     for a, b, d in FRAME_WAITS if a >= t0) or "none"


def serial_pass(self, clock) -> None:
    """``UnitPass._run_some`` as before the blocked pass: one thread, the queued units
    edited, compared and shaded as whole arrays, then the new (U, P) arrays copied
    from the kept ones with the queued rows set (``previous_pass``'s body)."""
    units = self.units
    every = units.size == self.shader.units.n_units
    rows = slice(None) if every else units
    self.params = params = self.shader.unit_params(self.shown, None if every else units)
    clock.mark("edit")
    self.differs = (params != self._kept[rows]).any(axis=1)
    if self.differs.all():
        self.moved, moved, fresh = units, rows, params
    else:
        self.moved = moved = units[self.differs]
        fresh = params[self.differs]
    before = self.table[moved].copy()
    clock.mark("compare")
    if len(self.moved):
        self.table[moved] = self._shading.srgb(moved, fresh)
    self.changed = self.moved[(self.table[moved] != before).any(axis=1)]
    clock.mark("shade")
    from appedit_viz.render import texel_shading

    if units.size * texel_shading.REPLACED_SHARE >= self.shader.units.n_units:
        into = self.spare or (None, None)
        self.displayed = _with_rows(self._displayed, rows, params, into[0])
        self.shaded = _with_rows(self._kept, moved, fresh, into[1])
    clock.mark("arrays")


def _with_rows(base, rows, values, into=None):
    if into is None or into.shape != base.shape or into.dtype != base.dtype:
        into = np.empty_like(base)
    if not isinstance(rows, slice):
        np.copyto(into, base)
    into[rows] = values
    return into


def previous_pass():
    """Context manager: texture passes run ``serial_pass`` (the in-process baseline of
    the blocked two-thread pass)."""
    import contextlib

    from appedit_viz.render.texel_shading import UnitPass

    @contextlib.contextmanager
    def patched():
        saved = UnitPass._run_some
        UnitPass._run_some = serial_pass
        try:
            yield
        finally:
            UnitPass._run_some = saved

    return patched()


def previous_way():
    """Context manager: a preview's texture pass as before this change (the in-process
    baseline of ``--ab``): one thread edits, compares and shades the queued units as
    whole arrays (``serial_pass``), and the model view starts it from its zero-delay
    refresh timer, behind whatever the GUI thread has queued, not when the preview is
    applied."""
    import contextlib

    from appedit_viz.qt.model_view import ModelView

    @contextlib.contextmanager
    def patched():
        saved = ModelView._on_influence
        ModelView._on_influence = lambda self, final=True: self._influence_timer.start()
        try:
            with previous_pass():
                yield
        finally:
            ModelView._on_influence = saved

    return patched()


def ab_strokes(app, win, probe: LatencyProbe, strokes: int) -> dict:
    """``strokes`` strokes in the open window, alternating the new way and the
    previous way (``previous_way``): per way, the medians of release -> first preview
    frame and of the first large pass's worker-thread CPU and page faults."""
    import contextlib

    rows: dict[str, list] = {"new": [], "previous": []}
    for i in range(strokes):
        way = "previous" if i % 2 else "new"
        with previous_way() if way == "previous" else contextlib.nullcontext():
            preview, *_ = stroke_to_preview(app, win, stroke_path(win, 1 + i % 5), probe)
        t0, t1 = LAST_MARKS["released"], LAST_MARKS["frame"]
        large = [d for at, n, d in win.view.pass_log if t0 <= at <= t1 + 0.001 and n > 16384]
        stages = large[0].stages if large else {}
        rows[way].append((preview, stages.get("cpu", float("nan")), stages.get("faults", 0)))
        spin(app, 0.3)
    med = statistics.median
    return {way: tuple(med(r[k] for r in got) for k in range(3)) + (len(got),)
            for way, got in rows.items() if got}


def bench_set(name: str, repeats: int, made: Path, shots: Path | None,
              per_appearance: bool = True, ab: int = 0) -> dict:
    from appedit_viz.qt.model_view import ModelView

    ModelView.per_appearance = per_appearance
    folder = resolve_set(name, made)
    tmp = Path(tempfile.mkdtemp(prefix="appedit-gui-textures-"))
    app, win = make_window(tmp)
    probe = LatencyProbe()
    opens, previews, solve_stalls, rebuilds, changes, spreads = [], [], [], [], [], []
    old_rebuilds = []
    ab_result: dict = {}
    first_influences, lights = [], []
    for k in range(repeats):
        opens.append(open_set(app, win, folder, probe))
        spreads.append(shows_texture(win))
        tag = "" if per_appearance else "-baseline"
        if shots is not None and k == 0:
            win.screenshot(shots / f"{folder.name}{tag}-open.png")
        win.view.set_radius(10.0)
        preview, influence, stall, change = stroke_to_preview(app, win, stroke_path(win, 0),
                                                              probe)
        previews.append(preview)
        first_influences.append(influence)
        solve_stalls.append(stall)
        changes.append(change)
        if shots is not None and k == 0:
            win.screenshot(shots / f"{folder.name}{tag}-stroke.png")
        # before the light and graph move; large sets only: a later stroke on a 1K set may
        # show its influences without a new frame (no colour changed), which
        # ``timed_release`` would wait for
        if ab and k == repeats - 1 and win.doc.n_samples > REBUILD_MAX_TEXELS:
            ab_result = ab_strokes(app, win, probe, ab)
        lights.append(light_drag(app, win, probe))
        if win.doc.n_samples <= REBUILD_MAX_TEXELS:  # issue 18's stall targets are at 1K
            new, old = rebuild_stalls(app, win, probe, (0.05, 0.1), k)
            rebuilds.append(new)
            old_rebuilds.append(old)
    idle = [idle_cpu(app) for _ in range(repeats)]
    result = {
        "name": name, "folder": str(folder), "texels": win.doc.n_samples,
        "nodes": getattr(win.doc.graph(), "nodes", win.doc.graph()).n_samples,
        "units": (win.view.texel_shader.units.n_units if win.view.texel_shader is not None
                  else win.doc.n_samples),
        "opens": opens, "previews": previews, "influences": first_influences,
        "solve_stalls": solve_stalls,
        "rebuild_stalls": rebuilds, "old_rebuild_stalls": old_rebuilds, "idle": idle,
        "light_stalls": lights,
        "pixel_spread": spreads,
        "stroke_change": changes,
        "ab": ab_result,
    }
    win.controller.cancel_all()
    win.controller.wait()
    win.close()
    spin(app, 0.2)
    ModelView.per_appearance = True
    return result


def table(results: list[dict], repeats: int, gauges: tuple[float, float],
          baselines: list[dict] = ()) -> str:
    med = statistics.median
    lines = [
        f"Medians of {repeats} open(s) per set in one window (first open in brackets); "
        f"machine gauge {gauges[0] * 1000:.1f} / {gauges[1] * 1000:.1f} ms (start / end).",
        "",
        "| set | texels | units | nodes | open -> shown s | open -> paintable s | open cpu s "
        "| target s | stroke -> first preview s (of it solve) | target s | stall solve ms "
        "| stall rebuild ms | stall light drag ms (its cpu) | stall open ms | idle CPU % "
        "| texture std | stroke change |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        opens = r["opens"]
        key = max(1, round(r["texels"] / 1e6))
        target = TARGETS.get(key, (float("nan"), float("nan")))
        rebuild = (f"{med(r['rebuild_stalls']) * 1000:.0f} (on the GUI thread "
                   f"{med(r['old_rebuild_stalls']) * 1000:.0f})" if r["rebuild_stalls"] else "-")
        lines.append(
            f"| {r['name']} | {r['texels']:,} | {r['units']:,} | {r['nodes']:,} "
            f"| {med(o.shown for o in opens):.2f} ({opens[0].shown:.2f}) "
            f"| {med(o.paintable for o in opens):.2f} ({opens[0].paintable:.2f}) "
            f"| {med(o.cpu for o in opens):.1f} | <= {target[0]:g} "
            f"| {med(r['previews']):.3f} ({med(r['influences']):.3f}) | < {target[1]:g} "
            f"| {med(r['solve_stalls']) * 1000:.0f} | {rebuild} "
            f"| {med(t for t, _ in r['light_stalls']) * 1000:.0f}"
            f" ({med(c for _, c in r['light_stalls']) * 1000:.0f}) "
            f"| {med(o.stall for o in opens) * 1000:.0f} "
            f"| {med(r['idle']) * 100:.2f} | {med(r['pixel_spread']):.1f} "
            f"| {med(r['stroke_change']):.1f} |")
    if baselines:
        lines += ["", "In-process baseline: the same window with every texel shaded and picked "
                  "on its own (``ModelView.per_appearance = False``), one open:", "",
                  "| set | open -> paintable s | ratio | stroke -> first preview s | ratio "
                  "| stall solve ms |", "|---|---|---|---|---|---|"]
        by_name = {r["name"]: r for r in results}
        for b in baselines:
            r = by_name[b["name"]]
            paint_b, paint_r = b["opens"][0].paintable, med(o.paintable for o in r["opens"])
            prev_b, prev_r = b["previews"][0], med(r["previews"])
            lines.append(f"| {b['name']} | {paint_b:.2f} | {paint_r / paint_b:.2f} x "
                         f"| {prev_b:.3f} | {prev_r / prev_b:.2f} x "
                         f"| {b['solve_stalls'][0] * 1000:.0f} |")
    with_ab = [r for r in results if r.get("ab")]
    if with_ab:
        lines += ["", "In-process A/B (``--ab``): after the last repeat's stroke, more "
                  "strokes in the same window alternating "
                  "the new way and the previous way (``previous_way``), medians:", "",
                  "| set | way | strokes | release -> first preview frame s "
                  "| first large pass: worker CPU ms | its page faults |",
                  "|---|---|---|---|---|---|"]
        for r in with_ab:
            for way, (preview, cpu, faults, count) in r["ab"].items():
                lines.append(f"| {r['name']} | {way} | {count} | {preview:.3f} "
                             f"| {cpu * 1000:.0f} | {faults:,.0f} |")
            new, old = r["ab"].get("new"), r["ab"].get("previous")
            if new and old:
                lines.append(f"| {r['name']} | ratio | | {new[0] / old[0]:.2f} x "
                             f"| {new[1] / old[1]:.2f} x | |")
    lines += ["", "Stage seconds of the last open (propagator timings):"]
    for r in results:
        marks = ", ".join(f"{k} {v:.2f}" for k, v in r["opens"][-1].marks.items())
        lines.append(f"- {r['name']}: {marks}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", nargs="+", default=["ambientcg_metal030"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--made", default=str(Path(tempfile.gettempdir()) / "texture-bench-sets"),
                        help="where generated sets (4k) are kept between runs")
    parser.add_argument("--baseline-sets", nargs="*", default=[],
                        help="also run these sets once with every texel shaded and picked on "
                             "its own (ModelView.per_appearance = False), for the ratio")
    parser.add_argument("--screenshots", help="write window grabs after open and stroke here")
    parser.add_argument("--out", help="also write the table here")
    parser.add_argument("--ab", type=int, default=0, metavar="STROKES",
                        help="on sets above 1.1 M texels, after the last repeat's stroke, "
                             "this many more strokes alternating "
                             "the new way and the previous way of the texture passes and "
                             "heatmap (an in-process A/B)")
    parser.add_argument("--trace", action="store_true",
                        help="print the traced GUI-thread slices between each stroke's first "
                             "preview and its frame")
    args = parser.parse_args(argv)
    if args.trace:
        global TRACE_RELEASES
        from appedit_viz.model.tracing import TRACE

        TRACE.enable(0.0, record_from=0.0005)
        TRACE_RELEASES = True
        record_frame_waits()
    shots = Path(args.screenshots) if args.screenshots else None
    if shots is not None:
        shots.mkdir(parents=True, exist_ok=True)
    gauge0 = speed_gauge()
    results, baselines = [], []
    for name in args.sets:
        results.append(bench_set(name, args.repeats, Path(args.made), shots, ab=args.ab))
        print(f"{name}: paintable {[round(o.paintable, 2) for o in results[-1]['opens']]} s, "
              f"preview {[round(p, 3) for p in results[-1]['previews']]} s", file=sys.stderr)
        if name in args.baseline_sets:
            baselines.append(bench_set(name, 1, Path(args.made), shots, per_appearance=False))
    text = table(results, args.repeats, (gauge0, speed_gauge()), baselines)
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
