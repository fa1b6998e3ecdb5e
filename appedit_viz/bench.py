"""``appedit-viz bench``: the paper's Table 1 and the interactive loop, against a baseline.

For each dataset (the paper-sized demos ``maple`` 65,537 and ``dove`` 239,700,
``steel`` 495,000 with ``--large``; a number means a clustered stand-in of
that size) it times, as medians over ``--repeats`` runs in this process:

- the stages of Table 1 (features, graph with k = 10, solve of 3 constraints)
  with nnz(A), iterations and peak memory, and the same stages of
  ``core.baseline`` (the paper's algorithm done plainly) with the ratio;
- the interactive loop: first preview after a stroke, re-solve after adding a
  stroke (warm start), a change of an edit value, a graph rebuild for a new
  alpha;
- ``propagate`` from file to edited file, ours and the baseline's, each in a
  fresh process (wall time and that process's peak RSS);
- kNN backends (recall against the exact lists, graph health) and solvers
  (iterations, time, error against a solution converged to 1e-10).

Every time is printed next to the error of its result against that tightly
converged solution. A demo that cannot be built falls back to the stand-in
of the same size, and the table says which data was used.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from appedit_viz.core import baseline, knn
from appedit_viz.core.atomic import write_text_atomic
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.editfile import edit_document, load_edit_file
from appedit_viz.core.edits import Constraint, EditBuffer, EditPlan, parse_edit
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import GraphSettings, graph_from_neighbors
from appedit_viz.core.knn import nearest_neighbors, recall
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.solve import LaplacianMultigrid, StartSettings, solve
from appedit_viz.core.system import build_system

PAPER_SIZES = {"maple": 65_537, "dove": 239_700, "steel": 495_000}
DEFAULT_SIZES = ("maple", "dove")
TIGHT_TOL = 1e-10  # the "converged" reference every error is measured against
INTERACTIVE_TOL = 1e-5  # the re-solve after a stroke
PREVIEW_ERROR, VISUAL_ERROR = 0.05, 0.01
STROKES_PER_REPEAT = 5  # the interactive loop is short: more samples of it per repeat
RECALL_ROWS = 20_000  # recall is estimated on this many random rows


# -- data ---------------------------------------------------------------------------
@dataclass
class Case:
    name: str
    source: str  # which data was used, for the table
    dataset: MaterialDataset
    model: object


def load_case(spec: str, log: Callable[[str], None] = print) -> Case:
    """A demo by name (stand-in if it cannot be built) or a stand-in of N samples."""
    from appedit_viz.materials import check_material
    from appedit_viz.plugins import REGISTRY, demo_generator

    if spec.isdigit():
        return _standin_case(spec, int(spec))
    if spec not in REGISTRY.names("demo"):
        raise InputError(f"unknown dataset '{spec}' (a demo name or a sample count)")
    try:
        ds = demo_generator(spec)()
        return Case(spec, f"demo '{spec}' ({ds.model})", ds, check_material(ds))
    except Exception as err:  # a demo still being written must not stop the bench
        size = PAPER_SIZES.get(spec, 65_536)
        log(f"bench: demo '{spec}' unavailable ({type(err).__name__}: {err}); "
            f"using the clustered stand-in with {size} samples")
        case = _standin_case(spec, size)
        case.source += f" (demo '{spec}' unavailable)"
        return case


def _standin_case(name: str, n: int) -> Case:
    from appedit_viz.materials import check_material

    ds = clustered_standin(n)
    return Case(name, f"clustered Ward stand-in, {n} samples", ds, check_material(ds))


def clustered_standin(n: int, seed: int = 0) -> MaterialDataset:
    """Ward samples in 8 anisotropic clusters joined by curved tubes, in random order.

    The shape the issue's measurements used: a texture whose Voronoi cells are
    either one of the clusters or a gradient along a tube between two of them;
    the sample order is random, as in scanned data, so mat-vecs start out
    gather-bound.
    """
    from appedit_builtins.brdf.ward import PARAMETERS as WARD

    rng = np.random.default_rng(seed)
    lows, highs = np.array([p.low for p in WARD]), np.array([p.high for p in WARD])
    centres = _ward_point(rng.random((8, 7)))
    positions = np.column_stack([rng.random(n), rng.random(n), np.zeros(n)])
    sites = rng.random((48, 2))
    cell = cKDTree(sites).query(positions[:, :2])[1]
    kind = rng.integers(0, 15, size=len(sites))  # 0..7 cluster, 8..14 tube c -> c+1
    params = np.empty((n, 7))
    for s in range(len(sites)):
        rows = np.flatnonzero(cell == s)
        params[rows] = _cell_params(rng, centres, int(kind[s]), len(rows))
    params = np.clip(params, lows + 1e-3, highs)
    order = rng.permutation(n)
    return MaterialDataset(
        model="ward", param_names=tuple(p.name for p in WARD), params=params[order],
        positions=positions[order], extras={"cell": cell[order]},
    )


def _cell_params(rng, centres: np.ndarray, kind: int, m: int) -> np.ndarray:
    if kind < 8:  # an anisotropic gaussian cluster
        spread = rng.normal(size=(7, 7)) * rng.uniform(0.002, 0.03, size=7)
        return centres[kind] + rng.normal(size=(m, 7)) @ spread
    a, b = centres[kind - 8], centres[kind - 7]  # a curved tube between two clusters
    bend = 0.5 * (a + b) + rng.normal(scale=0.1, size=7)
    t = rng.random(m)[:, None]
    curve = (1 - t) ** 2 * a + 2 * t * (1 - t) * bend + t**2 * b
    return curve + rng.normal(scale=0.005, size=(m, 7))


def _ward_point(u: np.ndarray) -> np.ndarray:
    """Unit-cube samples to plausible Ward parameters (alpha log-uniform)."""
    out = np.empty_like(u)
    out[:, :3] = 0.05 + 0.8 * u[:, :3]
    out[:, 3:6] = 0.02 + 0.3 * u[:, 3:6]
    out[:, 6] = np.exp(np.log(0.03) + u[:, 6] * np.log(0.5 / 0.03))
    return out


def make_strokes(dataset: MaterialDataset, count: int = 3, seed: int = 1) -> list[np.ndarray]:
    """``count`` disjoint brush dabs: the samples nearest in space to random centres."""
    n = dataset.n_samples
    size = max(10, n // 1000)
    tree = cKDTree(dataset.positions)
    rng = np.random.default_rng(seed)
    taken = np.zeros(n, dtype=bool)
    strokes = []
    for i in rng.permutation(n):
        if len(strokes) == count:
            break
        dab = tree.query(dataset.positions[i], k=size)[1]
        if not taken[dab].any():
            taken[dab] = True
            strokes.append(np.sort(dab))
    return strokes


def make_constraints(model, strokes: list[np.ndarray], value: float = 0.8) -> list[Constraint]:
    """First constraint scales the first group, the second the next, the third keeps."""
    groups = list(model.groups)
    edits = [{groups[0]: {"scale": value}}, {groups[min(1, len(groups) - 1)]: {"scale": 1.25}}]
    return [Constraint(f"c{c}", s, parse_edit(model, edits[c] if c < len(edits) else {}))
            for c, s in enumerate(strokes)]


# -- measuring ----------------------------------------------------------------------
class PeakRSS:
    """Peak resident memory while the block runs.

    On Linux the kernel's own high-water mark is reset on entry (``5`` to
    ``/proc/self/clear_refs``) and read on exit: exact, and nothing runs
    beside the timed code. A thread polling the RSS every 3 ms (the fallback)
    misses short peaks and, at 2 cores, took ~10 ms from a ~100 ms stroke
    preview (measured, alternating runs).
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


class Samples:
    """Repeated measurements of named figures; the table shows their medians."""

    def __init__(self):
        self.values: dict[str, list[float]] = {}

    def add(self, key: str, value: float) -> None:
        self.values.setdefault(key, []).append(float(value))

    def timed(self, key: str, fn: Callable, *args, **kwargs):
        with PeakRSS() as mem:
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            self.add(key, time.perf_counter() - t0)
        self.add(key + ".mem_mb", mem.mb)
        return out

    def medians(self) -> dict[str, float]:
        return {k: float(np.median(v)) for k, v in self.values.items()}


def max_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max())


# -- one dataset ----------------------------------------------------------------------
@dataclass
class Refs:
    """Tightly converged influences (C, N) every error is measured against."""

    ours: np.ndarray  # on our graph, first constraint set
    added: np.ndarray  # on our graph, after the added stroke
    exact_graph: np.ndarray  # on the baseline's exact-kNN graph


def tight_solution(laplacian, strokes: list[np.ndarray]) -> np.ndarray:
    """(C, N) influences at relative residual 1e-10 (cached multigrid, float64 CG)."""
    n = laplacian.shape[0]
    paint, rhs = np.zeros(n), np.zeros((n, len(strokes)))
    for c, s in enumerate(strokes):
        paint[s], rhs[s, c] = 1.0, 1.0
    result = LaplacianMultigrid(laplacian).solve(paint, rhs, tol=TIGHT_TOL, maxiter=5000)
    return np.clip(result.solution.T, 0.0, 1.0)


def added_stroke(case: Case, strokes: list[np.ndarray], ref: np.ndarray) -> list[np.ndarray]:
    """Strokes after painting a new dab where constraint 0 already reaches furthest."""
    taken = np.zeros(case.dataset.n_samples, dtype=bool)
    for s in strokes:
        taken[s] = True
    score = np.where(taken, -1.0, ref[0])
    size = len(strokes[0])
    dab = cKDTree(case.dataset.positions).query(case.dataset.positions[np.argmax(score)],
                                                k=3 * size)[1]
    dab = dab[~taken[dab]][:size]
    return [np.union1d(strokes[0], dab), *strokes[1:]]


class Timeline:
    """Preview callback: when each CG iterate arrived; scored after the solve.

    Only a copy is taken during the solve, so the measurement adds one
    memcpy per iteration, not the scoring.
    """

    def __init__(self, reference_kept: np.ndarray):
        self.reference = reference_kept  # (M, C)
        self.t0 = time.perf_counter()
        self.iterates: list[tuple[float, np.ndarray]] = []

    def __call__(self, it: int, x: np.ndarray, res: np.ndarray) -> None:
        self.iterates.append((time.perf_counter() - self.t0, x.copy()))

    @property
    def points(self) -> list[tuple[float, float]]:
        return [(t, max_error(np.clip(x, 0.0, 1.0), self.reference)) for t, x in self.iterates]

    def time_to(self, error: float) -> float:
        return next((t for t, e in self.points if e <= error), float("inf"))


def _timed_influence(s: Samples, key: str, prop: Propagator, cons, ref, warm: bool):
    """Solve through the Propagator, recording the time to preview and visual accuracy."""
    kept = build_system(prop.graph(), [c.samples for c in cons]).kept
    line = Timeline(ref[:, kept].T)

    def call():
        line.t0 = time.perf_counter()  # inside the timed span: preview <= total
        return prop.influence(cons, preview=line, warm_start=warm)

    inf = s.timed(key, call)
    s.add(key + ".preview", line.time_to(PREVIEW_ERROR))
    s.add(key + ".visual", line.time_to(VISUAL_ERROR))
    s.add(key + ".error", max_error(inf.values, ref))
    s.add(key + ".iterations", int(inf.result.iterations.max()))
    return inf


def run_ours(s: Samples, case: Case, strokes, refs: Refs | None, info: dict):
    """Table 1 stages and the interactive loop, through the Propagator the app uses."""
    ds, model = case.dataset, case.model
    prop = Propagator(ds, model, PropagationSettings(solver="amg", tol=INTERACTIVE_TOL))
    cons = make_constraints(model, strokes)
    feats = s.timed("ours.features", prop.features)
    graph = s.timed("ours.graph", prop.graph)
    s.timed("ours.solver_setup", prop.multigrid)
    info.update(nnz_A=graph.nnz_system, graph=graph.stats,
                levels=len(prop.multigrid().prolongators) + 1)
    if refs is None:
        return prop, feats, graph
    more = make_constraints(model, added_stroke(case, strokes, refs.ours))
    for _ in range(STROKES_PER_REPEAT):  # first stroke set from nothing, then a stroke added
        inf = _timed_influence(s, "ours.solve", prop, cons, refs.ours, warm=False)
        _timed_influence(s, "ours.added", prop, more, refs.added, warm=True)
    changed = make_constraints(model, strokes, value=0.6)
    buffer = EditBuffer(ds.params)  # as the document keeps it between edit changes
    before = buffer.apply(EditPlan(model, cons), inf.values).copy()
    edited = s.timed("ours.edit_value",
                     lambda: buffer.apply(EditPlan(model, changed), inf.values))
    run_reshade(s, case, before, edited, buffer.edited_columns)
    run_start_settings(s, prop, cons, more, refs)
    prop.settings = replace(prop.settings, graph=replace(prop.settings.graph, alpha=0.3))
    s.timed("ours.alpha_graph", prop.graph)
    s.timed("ours.alpha_solver_setup", prop.multigrid)
    return prop, feats, graph


# What was tried for the first preview after a stroke: (label, coarse V-cycle sweeps,
# start settings; None: CG from the warm start without the coarse-corrected start).
START_SETTINGS: tuple[tuple[str, int, StartSettings | None], ...] = (
    ("default", 1, StartSettings()),
    ("no corrected start", 1, None),
    ("no fine sweep after the correction", 1, StartSettings(sweeps=0)),
    ("4 coarse CG steps", 1, StartSettings(steps=4)),
    ("2 fine sweeps, 3 coarse CG steps", 1, StartSettings(sweeps=2, steps=3)),
    ("V(2,2) coarse cycles", 2, StartSettings()),
    ("V(2,2) coarse cycles, 2 fine sweeps, 3 coarse CG steps", 2,
     StartSettings(sweeps=2, steps=3)),
)
STROKES_PER_SETTING = 2


def run_start_settings(s: Samples, prop: Propagator, cons, more, refs: Refs) -> None:
    """The added stroke under each of ``START_SETTINGS``: the error after CG iterations 1
    and 2 and the time of each, so that what the first preview costs can be checked."""
    mg = prop.multigrid()
    kept = build_system(prop.graph(), [c.samples for c in more]).kept
    saved = (mg.sweeps, mg.start, mg.coarse_start)
    try:
        for i, (_label, sweeps, start) in enumerate(START_SETTINGS):
            mg.sweeps, mg.coarse_start = sweeps, start is not None
            mg.start = start or StartSettings()
            for _ in range(STROKES_PER_SETTING):
                prop.influence(cons, warm_start=False)  # the stroke set before the new dab
                line = Timeline(refs.added[:, kept].T)
                line.t0 = time.perf_counter()
                prop.influence(more, preview=line, warm_start=True)
                points = line.points
                for it in (1, 2):
                    t, e = points[it - 1] if len(points) >= it else (np.inf, np.inf)
                    s.add(f"start.{i}.t{it}", t)
                    s.add(f"start.{i}.e{it}", e)
                s.add(f"start.{i}.preview", line.time_to(PREVIEW_ERROR))
                s.add(f"start.{i}.visual", line.time_to(VISUAL_ERROR))
    finally:
        mg.sweeps, mg.start, mg.coarse_start = saved


def run_reshade(s: Samples, case: Case, before: np.ndarray, after: np.ndarray,
                columns: np.ndarray) -> None:
    """The model view's re-shade after an edit change: only changed rows (compared in the
    edited ``columns``, as the view does), against shading all rows."""
    if not case.model.interactive:
        return
    from appedit_viz.render.shading import Shader  # numpy only; the view's shading

    def shader() -> Shader:
        sh = Shader(case.model, case.dataset.positions, np.tile([0.0, 0.0, 1.0], (len(before), 1)))
        sh.set_light([0.3, 0.2, 1.0])
        sh.set_eye([0.5, 0.5, 3.0])
        return sh

    ours = shader()
    ours.colours(before)
    s.timed("ours.reshade", ours.colours, after, None, columns)
    s.add("ours.reshade.rows", ours.last_shaded)
    s.timed("base.reshade", shader().colours, after)


def run_baseline(s: Samples, case: Case, strokes, refs: Refs | None):
    feats = s.timed("base.features", baseline.features, case.model, case.dataset.params)
    idx, dist = s.timed("base.knn", baseline.neighbors, feats, 10)
    z = s.timed("base.weights", baseline.weights, idx, dist)
    s.add("base.graph", s.values["base.knn"][-1] + s.values["base.weights"][-1])
    s.add("base.matvec", matvec_seconds(baseline_laplacian(z)))
    u, iterations = s.timed("base.solve", baseline.solve, z, strokes)
    s.add("base.solve.iterations", max(iterations))
    if refs is not None:
        s.add("base.solve.error", max_error(u, refs.exact_graph))
    return z, u


def run_knn(s: Samples, points: np.ndarray, info: dict) -> None:
    """Backends against exact neighbours of the same points, and each graph's health."""
    exact, exact_dist = s.timed("knn.exact", nearest_neighbors, points, 10, "exact")
    rows = np.random.default_rng(0).choice(len(points), min(RECALL_ROWS, len(points)),
                                           replace=False)
    runs = (("knn.approx", "approx", None), ("knn.descent10", "pynndescent", 11),
            ("knn.descent16", "pynndescent", knn.DESCENT_BUILD_NEIGHBORS))
    for key, backend, build in runs:
        idx, dist = s.timed(key, nearest_neighbors, points, 10, backend, build_neighbors=build)
        s.add(key + ".recall", recall(idx[rows], exact[rows]))
        g = graph_from_neighbors(idx, dist, GraphSettings())
        info.setdefault("knn_health", {})[key] = g.stats
    g = graph_from_neighbors(exact, exact_dist, GraphSettings())
    info["knn_health"]["knn.exact"] = g.stats


def run_solvers(s: Samples, prop: Propagator, strokes, ref: np.ndarray) -> None:
    """The same system by each solver; error against the 1e-10 solution."""
    system = build_system(prop.graph(), strokes)
    ref_kept = ref[:, system.kept].T
    for key, method, tol in (("solver.jacobi", "jacobi", 1e-6), ("solver.pyamg", "amg", 1e-6)):
        r = s.timed(key, solve, system.matrix, system.rhs, method, tol, 20_000)
        _solver_figures(s, key, r, ref_kept)
    mg = prop.multigrid()
    paint = np.zeros(system.n_samples)
    paint[system.kept] = system.rhs.sum(axis=1)
    full = np.zeros((system.n_samples, system.n_constraints))
    full[system.kept] = system.rhs
    for key, tol in (("solver.mg5", INTERACTIVE_TOL), ("solver.mg8", 1e-8)):
        r = s.timed(key, mg.solve, paint, full, tol)
        r.solution = r.solution[system.kept]
        _solver_figures(s, key, r, ref_kept)


def _solver_figures(s: Samples, key: str, r, ref_kept: np.ndarray) -> None:
    s.add(key + ".iterations", int(r.iterations.max()))
    s.add(key + ".error", max_error(np.clip(r.solution, 0.0, 1.0), ref_kept))
    s.add(key + ".setup", r.setup_seconds)


# -- from file to edited file, each in a fresh process ---------------------------------
def write_inputs(case: Case, strokes, folder: Path) -> tuple[Path, Path]:
    from appedit_viz.materials import save_material

    material, edits = folder / f"{case.name}.npz", folder / f"{case.name}.edits.json"
    save_material(material, case.dataset)
    doc = edit_document(make_constraints(case.model, strokes))
    write_text_atomic(edits, json.dumps(doc))
    return material, edits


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
    forked child would include the parent's pages at fork time.
    """
    peak_file = folder / "peak.txt"
    env = dict(os.environ, APPEDIT_BENCH_PEAK=str(peak_file))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PEAK_SNIPPET + code, *argv], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        err = proc.stderr.decode(errors="replace").strip()[-300:]
        raise RuntimeError(f"{' '.join(argv[:2])} failed: {err}")
    peak_kb = float(peak_file.read_text() or 0) if peak_file.exists() else float("nan")
    return seconds, peak_kb / 1024


def run_end_to_end(s: Samples, material: Path, edits: Path, folder: Path) -> None:
    ours_out, base_out = folder / "ours_out.npz", folder / "base_out.npz"
    cli = "from appedit_viz.cli import main; sys.exit(main(sys.argv[1:]))"
    t, mb = run_process(cli, ["-q", "propagate", str(material), "--edits", str(edits),
                              "--out", str(ours_out)], folder)
    s.add("ours.e2e", t)
    s.add("ours.e2e.mem_mb", mb)
    base = ("from appedit_viz.bench import baseline_propagate\n"
            "sys.exit(baseline_propagate(*sys.argv[1:]))")
    t, mb = run_process(base, [str(material), str(edits), str(base_out)], folder)
    s.add("base.e2e", t)
    s.add("base.e2e.mem_mb", mb)
    s.add("e2e.param_difference", _param_difference(ours_out, base_out))


def _param_difference(a: Path, b: Path) -> float:
    """Largest difference between two edited materials' parameters."""
    from appedit_viz.core.interchange import read_npz

    return max_error(read_npz(a).params, read_npz(b).params)


def baseline_propagate(material: str, edits: str, out: str) -> int:
    """The baseline's ``propagate``: file in, edited file out, nothing cached."""
    from appedit_viz.materials import load_material, save_material

    dataset, model = load_material(material)
    constraints = load_edit_file(edits, model, dataset.n_samples).constraints
    feats = baseline.features(model, dataset.params)
    z = baseline.weights(*baseline.neighbors(feats, 10))
    influence, _ = baseline.solve(z, [c.samples for c in constraints])
    edited = EditPlan(model, constraints).apply(dataset.params, np.clip(influence, 0, 1))
    save_material(out, dataset.with_params(edited))
    return 0


# -- driver -----------------------------------------------------------------------------
def bench_case(case: Case, repeats: int, log: Callable[[str], None]) -> dict:
    """Every figure of one dataset: medians over ``repeats`` runs, plus graph facts."""
    strokes = make_strokes(case.dataset)
    info: dict = {"source": case.source, "samples": case.dataset.n_samples,
                  "painted": [len(x) for x in strokes]}
    s = Samples()
    log(f"bench: {case.name}: {case.source}; references (residual {TIGHT_TOL:g})")
    prop, feats, graph = run_ours(Samples(), case, strokes, None, info)
    z, _ = run_baseline(Samples(), case, strokes, None)
    ours_ref = tight_solution(graph.laplacian(), strokes)
    more = added_stroke(case, strokes, ours_ref)
    refs = Refs(ours_ref, tight_solution(graph.laplacian(), more),
                tight_solution(baseline_laplacian(z), strokes))
    info["painted_after_stroke"] = [len(x) for x in more]
    with tempfile.TemporaryDirectory(prefix="appedit-bench-") as tmp:
        material, edits = write_inputs(case, strokes, Path(tmp))
        for r in range(repeats):
            log(f"bench: {case.name}: repeat {r + 1}/{repeats}")
            prop, feats, _ = run_ours(s, case, strokes, refs, info)
            run_baseline(s, case, strokes, refs)
            run_knn(s, feats.vectors, info)
            run_solvers(s, Propagator(case.dataset, case.model), strokes, refs.ours)
            run_end_to_end(s, material, edits, Path(tmp))
    s.add("ours.vs_exact_graph", max_error(refs.ours, refs.exact_graph))
    s.add("ours.vs_exact_graph.p999", float(np.quantile(np.abs(refs.ours - refs.exact_graph),
                                                        0.999)))
    return {"name": case.name, "info": info, "median": s.medians(), "repeats": repeats}


def matvec_seconds(matrix, runs: int = 9) -> float:
    """Median time of one scipy ``A @ x``: the gauge of how fast the shared machine is today."""
    x = np.random.default_rng(0).random(matrix.shape[1])
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        matrix @ x
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def baseline_laplacian(z):
    import scipy.sparse as sp

    return (sp.diags(np.asarray(z.sum(axis=1)).ravel()) - z).tocsr()


def machine() -> dict:
    """Cores, CPU model, RAM and library versions, for the table's header."""
    import numba
    import pyamg
    import pynndescent
    import scipy

    cpu = "unknown"
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        cpu = next(line.split(":", 1)[1].strip() for line in lines if "model name" in line)
        ram = int(Path("/proc/meminfo").read_text().split()[1]) / 2**20
    except (OSError, StopIteration, ValueError):
        ram = float("nan")
    return {
        "cpu": cpu, "cores": os.cpu_count(), "ram_gb": round(ram, 1),
        "python": platform.python_version(), "numpy": np.__version__,
        "scipy": scipy.__version__, "pyamg": pyamg.__version__,
        "pynndescent": pynndescent.__version__, "numba": numba.__version__,
        "system": platform.platform(), "load": "n/a",
    }


def warm_up_descent(log: Callable[[str], None]) -> None:
    """Pay numba's one-off compile of pynndescent before anything is timed."""
    def report(stage: str, fraction: float, message: str) -> None:
        if fraction == 0.0:
            log(f"bench: {message}")

    if knn.warm_up(report):
        log("bench: compiled once; later runs load it from numba's cache")


def run_bench(args) -> int:
    quiet = bool(getattr(args, "quiet", False))
    log = (lambda _msg: None) if quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    specs = list(args.sizes or DEFAULT_SIZES)
    if getattr(args, "large", False) and "steel" not in specs:
        specs.append("steel")
    repeats = int(3 if args.repeats is None else args.repeats)
    if repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {repeats}")
    cases = [load_case(spec, log) for spec in specs]
    warm_up_descent(log)
    load_start = os.getloadavg()[0]
    results = [bench_case(case, repeats, log) for case in cases]
    host = machine()
    host["load"] = f"{load_start:.1f} / {os.getloadavg()[0]:.1f}"
    command = "appedit-viz bench --sizes " + " ".join(specs) + f" --repeats {repeats}"
    text = render(results, host, command + (f" --out {args.out}" if args.out else ""))
    print(text)
    if args.out:
        write_text_atomic(args.out, text)
        log(f"bench: wrote {args.out}")
    return 0


# -- the table --------------------------------------------------------------------------
def _s(v: float | None) -> str:
    """Seconds, readable from 1 ms to minutes."""
    if v is None or not np.isfinite(v):
        return "not reached"
    return f"{v * 1000:.0f} ms" if v < 1 else f"{v:.2f} s"


def _ms(v: float | None) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v * 1000:.1f} ms"


def _ratio(ours: float, base: float) -> str:
    return f"{ours / base:.3f} x" if base > 0 else "-"


def render(results: list[dict], host: dict, command: str) -> str:
    lines = [
        "# Performance", "",
        "Generated by `appedit_viz/bench.py` from an actual run; do not edit by hand.", "",
        f"Command: `{command}`", "",
        f"Machine: {host['cpu']}, {host['cores']} cores, {host['ram_gb']} GB RAM; "
        f"{host['system']}; Python {host['python']}, numpy {host['numpy']}, scipy "
        f"{host['scipy']}, pyamg {host['pyamg']}, pynndescent {host['pynndescent']}, numba "
        f"{host['numba']}. The machine is shared: figures are medians over the repeats, and "
        "ratios are against the baseline run in the same process on the same data. Load "
        f"average (1 min) at the start and end of the run: {host['load']}. Its speed also "
        "changes from day to day (seen: 2-3 x, baseline included); the Data table's last "
        "column, one scipy mat-vec of the baseline's Laplacian in file order, gauges it "
        "(the issue measured 13 ms at 240k).", "",
        "Errors are the largest absolute difference of any influence value from the "
        f"solution converged to a relative residual of {TIGHT_TOL:g} on the same graph; "
        "the baseline's on its own (exact-kNN) graph.", "",
    ]
    for section in (_data_table, _targets_table, _stage_table, _loop_table, _start_table,
                    _knn_table, _solver_table):
        lines += section(results) + [""]
    return "\n".join(lines)


def _data_table(results) -> list[str]:
    out = ["## Data", "", "| dataset | data used | samples | nnz(A) | kNN backend (auto) | "
           "multigrid levels | painted per constraint | repeats | A@x, scipy |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        i = r["info"]
        out.append(f"| {r['name']} | {i['source']} | {i['samples']} | {i['nnz_A']} | "
                   f"{i['graph'].get('knn_backend', '?')} | {i['levels']} | "
                   f"{', '.join(map(str, i['painted']))} | {r['repeats']} | "
                   f"{_ms(r['median'].get('base.matvec'))} |")
    return out


def _targets_table(results) -> list[str]:
    """The issue's targets, each checked against this run's medians."""
    out = ["## Targets", "", "| dataset | target | measured | met |", "|---|---|---|---|"]
    for r in results:
        m, n = r["median"], r["name"]
        speedup = m["base.graph"] / m["ours.graph"]
        rows = [
            ("propagate file to file <= 0.2 x baseline", m["ours.e2e"] / m["base.e2e"] <= 0.2,
             f"{m['ours.e2e'] / m['base.e2e']:.3f} x"),
            ("re-solve after a stroke, within 0.01, < 0.5 s", m["ours.added.visual"] < 0.5,
             _s(m["ours.added.visual"])),
            ("first preview after a stroke, within 0.05, < 0.1 s",
             m["ours.added.preview"] < 0.1, _s(m["ours.added.preview"])),
            ("edit value change < 50 ms", m["ours.edit_value"] < 0.05, _s(m["ours.edit_value"])),
            ("graph >= 3 x faster than the baseline kd-tree, recall >= 0.98",
             speedup >= 3 and _auto_recall(r) >= 0.98,
             f"{speedup:.1f} x, recall {_auto_recall(r):.4f}"),
            ("peak memory of propagate < 2 GB", m["ours.e2e.mem_mb"] < 2048,
             f"{m['ours.e2e.mem_mb']:.0f} MB"),
        ]
        out += [f"| {n} | {t} | {v} | {'yes' if ok else 'no'} |" for t, ok, v in rows]
    return out


def _auto_recall(r: dict) -> float:
    """Recall of the backend our graph stage used (exact: 1)."""
    used = r["info"]["graph"].get("knn_backend", "exact")
    key = {"approx": "knn.approx.recall", "pynndescent": "knn.descent16.recall"}.get(used)
    return r["median"][key] if key else 1.0


def _stage_table(results) -> list[str]:
    out = ["## Table 1 stages and propagate, ours against the baseline", "",
           "Baseline: full raw feature matrix, exact kd-tree (1 thread), Jacobi-CG one "
           "right-hand side at a time to residual 1e-6, float64. Ours: subset PCA, the kNN "
           "backend `auto` picks (see Data), multigrid-CG on all "
           f"constraints at once to residual {INTERACTIVE_TOL:g}. Peak = resident memory of "
           "the bench process during the stage (it also holds the other stages' data); for "
           "propagate, the peak RSS of that process alone.", "",
           "| dataset | stage | ours | peak MB | baseline | peak MB | ours / baseline | notes |",
           "|---|---|---|---|---|---|---|---|"]
    for r in results:
        m = r["median"]
        rows = [
            ("features", "ours.features", "base.features", ""),
            ("graph (k = 10)", "ours.graph", "base.graph", ""),
            ("solve, 3 constraints", "ours.solve", "base.solve",
             f"iterations {m['ours.solve.iterations']:.0f} vs {m['base.solve.iterations']:.0f}"
             f" (per rhs); error {m['ours.solve.error']:.1e} vs {m['base.solve.error']:.1e}"),
            ("propagate, file to file", "ours.e2e", "base.e2e",
             f"edited parameters differ by at most {m['e2e.param_difference']:.1e}"),
        ]
        for label, ours, base, note in rows:
            mem = m.get(base + ".mem_mb", m.get("base.knn.mem_mb", 0.0))
            out.append(f"| {r['name']} | {label} | {_s(m[ours])} | {m[ours + '.mem_mb']:.0f} | "
                       f"{_s(m[base])} | {mem:.0f} | {_ratio(m[ours], m[base])} | {note} |")
        out.append(f"| {r['name']} | multigrid set-up (once per graph) | "
                   f"{_s(m['ours.solver_setup'])} | {m['ours.solver_setup.mem_mb']:.0f} | - | - "
                   "| - | RCM order, aggregation, coarse Laplacians |")
    return out


def _start_table(results) -> list[str]:
    """The first preview after a stroke under each start setting the solver was tuned over."""
    out = ["## First preview after a stroke: start settings compared", "",
           "The added stroke of the interactive loop, solved from the previous influences "
           "under each setting: the coarse-corrected start (level-1 CG steps, then damped "
           "Jacobi sweeps on the fine level) and the V-cycle below the finest level of the "
           "hybrid preconditioner. Errors are deterministic; times are medians over "
           f"{STROKES_PER_SETTING} strokes per repeat, from the call (assembly and per-stroke "
           "multigrid included).", "",
           "| dataset | setting | error after CG iteration 1 | after 2 | iteration 1 at | "
           "iteration 2 at | first preview (0.05) | visual (0.01) |",
           "|---|---|---|---|---|---|---|---|"]
    for r in results:
        m = r["median"]
        for i, (label, _sweeps, _start) in enumerate(START_SETTINGS):
            if f"start.{i}.e1" not in m:
                continue
            out.append(f"| {r['name']} | {label} | {m[f'start.{i}.e1']:.3f} | "
                       f"{m[f'start.{i}.e2']:.3f} | {_s(m[f'start.{i}.t1'])} | "
                       f"{_s(m[f'start.{i}.t2'])} | {_s(m[f'start.{i}.preview'])} | "
                       f"{_s(m[f'start.{i}.visual'])} |")
    return out


def _loop_table(results) -> list[str]:
    out = ["## The interactive loop", "",
           f"Preview: time from the call to the first CG iterate within {PREVIEW_ERROR} of the "
           f"converged influence; visual: within {VISUAL_ERROR}. Times include assembling the "
           "system and the per-stroke multigrid (Galerkin products of the paint diagonal). "
           f"Medians over {STROKES_PER_REPEAT} strokes per repeat.", "",
           "| dataset | step | time | target | notes |", "|---|---|---|---|---|"]
    for r in results:
        m, n = r["median"], r["name"]
        out += [
            f"| {n} | first stroke set: first preview | {_s(m['ours.solve.preview'])} | "
            "< 100 ms | cold start (no previous solution) |",
            f"| {n} | first stroke set: visually converged | {_s(m['ours.solve.visual'])} | - | "
            f"full solve {_s(m['ours.solve'])}, error {m['ours.solve.error']:.1e} |",
            f"| {n} | stroke added: first preview | {_s(m['ours.added.preview'])} | < 100 ms | "
            "warm start from the previous influences |",
            f"| {n} | stroke added: visually converged | {_s(m['ours.added.visual'])} | < 0.5 s |"
            f" full solve {_s(m['ours.added'])}, {m['ours.added.iterations']:.0f} iterations, "
            f"error {m['ours.added.error']:.1e} |",
            f"| {n} | edit value changed (all samples) | {_s(m['ours.edit_value'])} | < 50 ms | "
            "no solve; only the edited columns of the kept result are rewritten |",
            *([f"| {n} | re-shade after that edit | {_s(m['ours.reshade'])} | < 100 ms | "
               f"{m['ours.reshade.rows']:.0f} rows changed; shading every sample: "
               f"{_s(m['base.reshade'])} ({_ratio(m['ours.reshade'], m['base.reshade'])}) |"]
              if "ours.reshade" in m else []),
            f"| {n} | new alpha: graph rebuild | {_s(m['ours.alpha_graph'])} | - | "
            f"+ multigrid set-up {_s(m['ours.alpha_solver_setup'])} |",
        ]
    return out


def _knn_table(results) -> list[str]:
    out = ["## kNN backends (k = 10)", "",
           f"Recall against exact neighbours of the same points ({RECALL_ROWS} random rows). "
           "Health of the graph each builds: largest in-degree (hubs), 99.9th percentile of "
           "the 10th-neighbour distance (failed queries), connected components.", "",
           "| dataset | backend | time | recall | max in-degree | 10th-NN distance p99.9 | "
           "components |", "|---|---|---|---|---|---|---|"]
    names = {"knn.exact": "exact kd-tree, leaf-order queries (2 threads)",
             "knn.approx": f"kd-tree, (1 + {knn.APPROX_EPS})-approximate, leaf order",
             "knn.descent10": "pynndescent, built with 10",
             "knn.descent16": "pynndescent, built with 16, kept 10 (default)"}
    for r in results:
        m, health = r["median"], r["info"]["knn_health"]
        for key, label in names.items():
            h = health[key]
            rec = f"{m[key + '.recall']:.4f}" if key + ".recall" in m else "1 (reference)"
            out.append(f"| {r['name']} | {label} | {_s(m[key])} | {rec} | {h['in_degree_max']} "
                       f"| {h['kth_distance_p999']:.4f} | {h['components']} |")
        out.append(f"| {r['name']} | baseline: exact kd-tree, file order, 1 thread | "
                   f"{_s(m['base.knn'])} | 1 | | | |")
    return out


def _solver_table(results) -> list[str]:
    out = ["## Solvers (3 constraints, same system)", "",
           "| dataset | solver | time | of which set-up | iterations | max error |",
           "|---|---|---|---|---|---|"]
    names = {"solver.jacobi": "Jacobi-CG, block, residual 1e-6",
             "solver.pyamg": "pyamg SA-CG per column, residual 1e-6 (set-up every solve)",
             "solver.mg5": f"cached multigrid-CG, block, hybrid cycle, residual "
                           f"{INTERACTIVE_TOL:g}",
             "solver.mg8": "cached multigrid-CG, residual 1e-8"}
    for r in results:
        m = r["median"]
        for key, label in names.items():
            out.append(f"| {r['name']} | {label} | {_s(m[key])} | {_s(m[key + '.setup'])} | "
                       f"{m[key + '.iterations']:.0f} | {m[key + '.error']:.1e} |")
        out.append(f"| {r['name']} | baseline: Jacobi-CG one rhs at a time, 1e-6 | "
                   f"{_s(m['base.solve'])} | - | {m['base.solve.iterations']:.0f} | "
                   f"{m['base.solve.error']:.1e} |")
        out.append(f"| {r['name']} | (converged, our features and graph vs the baseline's; "
                   f"99.9th percentile {m['ours.vs_exact_graph.p999']:.1e}) | | | | "
                   f"{m['ours.vs_exact_graph']:.1e} |")
    return out
