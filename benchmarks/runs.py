"""The runs of one dataset: ours through the Propagator the application uses, the
baseline, kNN backends, solvers, and ``propagate`` from file to file in fresh processes."""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from appedit_viz.core import knn
from appedit_viz.core.atomic import write_text_atomic
from appedit_viz.core.editfile import edit_document
from appedit_viz.core.edits import EditBuffer, EditPlan
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import GraphSettings, graph_from_neighbors
from appedit_viz.core.knn import nearest_neighbors, recall
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.reduction import ReductionSettings
from appedit_viz.core.solvers import LaplacianMultigrid, solve
from appedit_viz.core.system import build_system
from benchmarks import baseline
from benchmarks.data import (
    DEFAULT_SIZES,
    Case,
    added_stroke,
    load_case,
    make_constraints,
    make_strokes,
)
from benchmarks.memory import run_process
from benchmarks.starts import run_start_settings
from benchmarks.timing import (
    INTERACTIVE_TOL,
    PREVIEW_ERROR,
    RECALL_ROWS,
    STROKES_PER_REPEAT,
    TIGHT_TOL,
    VISUAL_ERROR,
    Samples,
    Timeline,
    matvec_seconds,
    max_error,
)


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


# Table 1 compares per-sample pipelines: the paper's has no appearance reduction, and the
# figures below index the graph by sample (benchmarks/texture_sets.py measures the reduction).
PER_SAMPLE = ReductionSettings(enabled=False)


def run_ours(s: Samples, case: Case, strokes, refs: Refs | None, info: dict):
    """Table 1 stages and the interactive loop, through the Propagator the app uses."""
    ds, model = case.dataset, case.model
    prop = Propagator(ds, model, PropagationSettings(solver="multigrid", tol=INTERACTIVE_TOL,
                                                     reduction=PER_SAMPLE))
    cons = make_constraints(model, strokes)
    feats = s.timed("ours.features", prop.features)
    graph = s.timed("ours.graph", prop.graph)
    s.timed("ours.solver_setup", prop.multigrid)
    info.update(nnz_A=graph.nnz_system, graph=graph.stats, levels=prop.multigrid().levels)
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
    run_start_settings(s, prop, cons, more, refs.added)
    prop.settings = replace(prop.settings, graph=replace(prop.settings.graph, alpha=0.3))
    s.timed("ours.alpha_graph", prop.graph)
    s.timed("ours.alpha_solver_setup", prop.multigrid)
    return prop, feats, graph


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
    s.add("base.matvec", matvec_seconds(baseline.laplacian(z)))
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
    for key, method, tol in (("solver.jacobi", "jacobi", 1e-6), ("solver.pyamg", "pyamg", 1e-6)):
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


def run_end_to_end(s: Samples, material: Path, edits: Path, folder: Path) -> None:
    """``appedit-viz propagate`` with the product's defaults (appearance reduction, the
    one-shot solver ``auto``) against the baseline's, each in a fresh process: wall
    seconds, the child's CPU seconds and its peak memory."""
    ours_out, base_out = folder / "ours_out.npz", folder / "base_out.npz"
    cli = "from appedit_viz.cli import main; sys.argv[0] = 'appedit-viz'; sys.exit(main())"
    base = "from benchmarks.baseline import propagate; sys.exit(propagate(*sys.argv[1:]))"
    runs = (("ours.e2e", cli, ["-q", "propagate", str(material), "--edits", str(edits),
                               "--out", str(ours_out)]),
            ("base.e2e", base, [str(material), str(edits), str(base_out)]))
    for key, code, argv in runs:
        cpu = _children_cpu()
        t, mb = run_process(code, argv, folder)
        s.add(key, t)
        s.add(key + ".cpu", _children_cpu() - cpu)
        s.add(key + ".mem_mb", mb)
    s.add("e2e.param_difference", param_difference(ours_out, base_out))


def _children_cpu() -> float:
    """User + system seconds of this process's finished children so far."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def param_difference(a: Path, b: Path) -> float:
    """Largest difference between two edited materials' parameters."""
    from appedit_viz.core.interchange import read_npz

    return max_error(read_npz(a).params, read_npz(b).params)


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
                tight_solution(baseline.laplacian(z), strokes))
    info["painted_after_stroke"] = [len(x) for x in more]
    with tempfile.TemporaryDirectory(prefix="appedit-bench-") as tmp:
        material, edits = write_inputs(case, strokes, Path(tmp))
        for r in range(repeats):
            log(f"bench: {case.name}: repeat {r + 1}/{repeats}")
            prop, feats, _ = run_ours(s, case, strokes, refs, info)
            run_baseline(s, case, strokes, refs)
            run_knn(s, feats.vectors, info)
            run_solvers(s, Propagator(case.dataset, case.model,
                                      PropagationSettings(reduction=PER_SAMPLE)),
                        strokes, refs.ours)
            run_end_to_end(s, material, edits, Path(tmp))
    s.add("ours.vs_exact_graph", max_error(refs.ours, refs.exact_graph))
    s.add("ours.vs_exact_graph.p999", float(np.quantile(np.abs(refs.ours - refs.exact_graph),
                                                        0.999)))
    return {"name": case.name, "info": info, "median": s.medians(), "repeats": repeats}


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


def run_bench(sizes: list[str] | None, repeats: int = 3, out: str | None = None,
              large: bool = False, quiet: bool = False) -> int:
    """Measure every dataset, print the Markdown report and write it to ``out``."""
    from benchmarks.report import kept_notes, render

    log = (lambda _msg: None) if quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    specs = list(sizes or DEFAULT_SIZES)
    if large and "steel" not in specs:
        specs.append("steel")
    if repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {repeats}")
    cases = [load_case(spec, log) for spec in specs]
    warm_up_descent(log)
    load_start = os.getloadavg()[0]
    results = [bench_case(case, repeats, log) for case in cases]
    host = machine()
    host["load"] = f"{load_start:.1f} / {os.getloadavg()[0]:.1f}"
    command = "python -m benchmarks --sizes " + " ".join(specs) + f" --repeats {repeats}"
    text = render(results, host, command + (f" --out {out}" if out else ""),
                  kept_notes(out) if out else "")
    print(text)
    if out:
        write_text_atomic(out, text)
        log(f"bench: wrote {out}")
    return 0
