"""The whole pipeline as one batch-runnable object (the "Logic" of the editor).

``Propagator`` owns a dataset and caches what depends only on it: features
(per dataset), graphs and their Laplacians (per graph settings), and the last
influence functions, the one warm start of the next solve (``last_influence``).
With the ``multigrid`` solver it also keeps, per graph, a ``LaplacianMultigrid``
(RCM ordering, aggregation, coarse Laplacians), so a stroke pays only for its
own solve; ``prepare()`` builds all of it ahead of the first stroke. The CLI
runs it once; the GUI keeps one per open document.

By default (``PropagationSettings.reduction``) the graph, the system and the
solve run on appearance nodes (core/reduction.py): distinct parameter rows,
merged within a feature tolerance (and split by space-time cells when
alpha > 0), each carrying its member count; influences are scattered back to
every sample. ``ReductionSettings(enabled=False)`` is the per-sample pipeline.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint, EditPlan
from appedit_viz.core.features import (
    DEFAULT_COMPONENTS,
    DEFAULT_DIRECTIONS,
    DEFAULT_SEED,
    DEFAULT_TRANSFORM,
    Features,
    compute_features,
)
from appedit_viz.core.graph import AppearanceGraph, GraphSettings, build_graph
from appedit_viz.core.progress import Progress, as_progress
from appedit_viz.core.reduction import (
    DistinctRows,
    ReducedSystem,
    Reduction,
    ReductionSettings,
    SampleGraph,
    build_reduced_system,
    check_memory,
    distinct_rows,
    reduce_samples,
)
from appedit_viz.core.solvers import (
    AUTO_SOLVER,
    DEFAULT_SOLVER,
    DEFAULT_TOL,
    LabelledSolution,
    LaplacianMultigrid,
    PreviewCallback,
    SolveResult,
    rows,
    solve,
    solver_name,
)
from appedit_viz.core.solvers.adaptive import (
    JACOBI_MAX_NODES,
    MULTIGRID_FIXED_SECONDS,
    JacobiBudget,
    SolverChoice,
)
from appedit_viz.core.system import InfluenceSystem, build_system


@dataclass
class PropagationSettings:
    """Everything the result depends on besides data and constraints."""

    graph: GraphSettings = field(default_factory=GraphSettings)
    solver: str = DEFAULT_SOLVER  # one of core.solvers.SOLVERS (older names mapped)
    tol: float = DEFAULT_TOL
    maxiter: int | None = None
    n_directions: int = DEFAULT_DIRECTIONS
    n_components: int = DEFAULT_COMPONENTS
    feature_seed: int = DEFAULT_SEED
    feature_transform: str = DEFAULT_TRANSFORM  # see core/features.py
    reduction: ReductionSettings = field(default_factory=ReductionSettings)

    def __post_init__(self) -> None:
        self.solver = solver_name(self.solver)


@dataclass
class Influence:
    """Influence functions of all constraints over all samples."""

    values: np.ndarray  # (C, N) float64, 0 in unconstrained components
    names: list[str]
    system: InfluenceSystem | ReducedSystem
    result: SolveResult
    node_values: np.ndarray | None = None  # (C, M) on the graph's nodes, when reduced


@dataclass
class _LastSolve:
    """The last finished solve: the warm start of the next one.

    ``ordered`` is the multigrid's solver-ordered solution with its product
    (valid on ``graph`` only); the other solvers start from ``influence``.
    """

    influence: Influence
    graph: tuple  # the Propagator's graph key (graph and reduction settings)
    ordered: LabelledSolution | None = None


class Propagator:
    """Features -> graph -> influence functions -> edited parameters."""

    def __init__(
        self, dataset: MaterialDataset, model: BRDFModel,
        settings: PropagationSettings | None = None,
    ):
        self.dataset = dataset
        self.model = model
        self.settings = settings or PropagationSettings()
        self.timings: dict[str, float] = {}
        self._features: Features | None = None
        self._rows: DistinctRows | None = None
        self._row_features: Features | None = None
        self._reductions: dict[tuple[float, bool, float], Reduction] = {}
        self._graphs: dict[tuple, tuple[AppearanceGraph, object]] = {}
        self._last: _LastSolve | None = None  # the one warm-start cache
        self._multigrid: dict[tuple, LaplacianMultigrid] = {}
        self._sample_graphs: dict[tuple, SampleGraph] = {}  # one per cached graph
        self.graph_capacity = 4  # graphs (with Laplacian and multigrid) kept, least recent out
        self.solver_choice: SolverChoice | None = None  # what ``auto`` did in the last solve

    # -- stages ---------------------------------------------------------------
    @property
    def reduced(self) -> bool:
        """Whether the graph's nodes are appearances (True) or samples."""
        return self.settings.reduction.enabled

    def distinct(self, progress: Progress | None = None) -> DistinctRows:
        """The dataset's distinct parameter rows (checks the memory first)."""
        if self._rows is None:
            check_memory(self.dataset.n_samples, self.dataset.n_params)
            as_progress(progress).report("features", 0.0, "finding distinct appearances")
            t0 = time.perf_counter()
            self._rows = distinct_rows(self.dataset.params)
            self.timings["distinct"] = time.perf_counter() - t0
        return self._rows

    def row_features(self, progress: Progress | None = None) -> Features:
        """Features of the distinct parameter rows (``distinct().first`` order)."""
        if self._row_features is None:
            rows = self.distinct(progress)
            t0 = time.perf_counter()
            s = self.settings
            params = self.dataset.params
            if rows.n_rows < len(params):  # else every row is distinct, in order: no copy
                params = params[rows.first]
            self._row_features = compute_features(
                self.model, params, s.n_directions, s.n_components,
                s.feature_seed, progress=progress, transform=s.feature_transform,
            )
            self.timings["features"] = time.perf_counter() - t0
        return self._row_features

    def reduction(self, progress: Progress | None = None) -> Reduction:
        """Samples grouped into the graph's nodes for the current settings."""
        rs = self.settings.reduction
        alpha = self.settings.graph.alpha
        key = (rs.tolerance, rs.spacing_cap, alpha)
        if key not in self._reductions:
            feats = self.row_features(progress)
            t0 = time.perf_counter()
            self._reductions[key] = reduce_samples(
                self.distinct(), feats.vectors, rs.tolerance, self.dataset.positions,
                self.dataset.sample_times(), alpha, rs.spacing_cap)
            self.timings["reduction"] = time.perf_counter() - t0
        return self._reductions[key]

    def features(self, progress: Progress | None = None) -> Features:
        """Features of every sample (reduced: copied from each sample's distinct row)."""
        if self._features is None and self.reduced:
            feats = self.row_features(progress)
            self._features = Features(
                vectors=feats.vectors[self.distinct().row_of], mean=feats.mean,
                basis=feats.basis, scale=feats.scale, explained=feats.explained,
                n_directions=feats.n_directions, seed=feats.seed, transform=feats.transform)
        if self._features is None:
            t0 = time.perf_counter()
            s = self.settings
            self._features = compute_features(
                self.model, self.dataset.params, s.n_directions, s.n_components,
                s.feature_seed, progress=progress, transform=s.feature_transform,
            )
            self.timings["features"] = time.perf_counter() - t0
        return self._features

    def _key(self, settings: GraphSettings | None = None) -> tuple:
        return (settings or self.settings.graph, self.settings.reduction)

    def graph(self, progress: Progress | None = None) -> AppearanceGraph:
        """The graph the solve runs on: over nodes when reduced, else over samples."""
        key = self._key()
        if key not in self._graphs:
            gs = self.settings.graph
            if self.reduced:
                red = self.reduction(progress)
                t0 = time.perf_counter()
                g = red.weight_graph(build_graph(red.vectors, gs, red.positions, red.times,
                                                 progress))
            else:
                feats = self.features(progress).vectors
                t0 = time.perf_counter()
                g = build_graph(
                    feats, gs, self.dataset.positions, self.dataset.sample_times(), progress
                )
            self._graphs[key] = (g, g.laplacian())
            self._evict()
            self.timings["graph"] = time.perf_counter() - t0
        self._graphs[key] = self._graphs.pop(key)  # most recently used last
        return self._graphs[key][0]

    def sample_graph(self, progress: Progress | None = None):
        """The graph indexed by samples (what views show): ``graph()`` itself when
        not reduced, else a ``SampleGraph`` over it."""
        graph = self.graph(progress)
        if not self.reduced:
            return graph
        key = self._key()
        views = self._sample_graphs
        if key not in views or views[key].nodes is not graph:
            views[key] = SampleGraph(graph, self.reduction())
        for old in [k for k in views if k not in self._graphs]:  # evicted graphs
            del views[old]
        return views[key]

    def has_graph(self, settings: GraphSettings) -> bool:
        """Whether the graph of ``settings`` is cached (selecting it costs nothing)."""
        return self._key(settings) in self._graphs

    def cached_graphs(self) -> list[GraphSettings]:
        """Settings of the cached graphs, least recently used first."""
        return [k[0] for k in self._graphs if k[1] == self.settings.reduction]

    def _evict(self) -> None:
        while len(self._graphs) > max(1, self.graph_capacity):
            old = next(iter(self._graphs))
            del self._graphs[old]
            self._multigrid.pop(old, None)
            if self._last is not None and self._last.graph == old:
                self._last.ordered = None  # it is in the order of the multigrid dropped

    def multigrid(self, progress: Progress | None = None) -> LaplacianMultigrid:
        """The per-graph part of the ``multigrid`` solve, built once and kept."""
        key = self._key()
        if key not in self._multigrid:
            self.graph(progress)
            t0 = time.perf_counter()
            self._multigrid[key] = LaplacianMultigrid(self._graphs[key][1], progress=progress)
            self.timings["solver_setup"] = time.perf_counter() - t0
        return self._multigrid[key]

    def prepare(self, progress: Progress | None = None) -> None:
        """Everything that does not depend on the paint, before the first stroke
        (``auto`` builds its multigrid only if a solve needs it)."""
        self.graph(progress)
        if self.settings.solver == "multigrid":
            self.multigrid(progress)

    def last_influence(self) -> Influence | None:
        """The last finished solve's influences (with its ``SolveResult``), or None."""
        return None if self._last is None else self._last.influence

    def influence(
        self,
        constraints: Sequence[Constraint],
        preview: PreviewCallback | None = None,
        progress: Progress | None = None,
        warm_start: bool = True,
        preview_values: Callable[[int, np.ndarray], None] | None = None,
        preview_interval: float = 0.0,
        preview_nodes: bool = False,
    ) -> Influence:
        """Solve A u_c = w_c for every constraint (one system, all columns).

        ``preview`` gets each CG iterate on the kept samples; ``preview_values``
        gets (C, N) influences over all samples, at most every
        ``preview_interval`` seconds (what a view draws); with ``preview_nodes``
        and the reduction, (C, M) influences on the graph's nodes instead
        (``reduction().scatter`` gives the samples'), so a preview costs no
        per-sample pass.
        """
        prog = as_progress(progress)
        graph = self.graph(prog)
        lap = self._graphs[self._key()][1]
        samples = [c.samples for c in constraints]
        red = self.reduction() if self.reduced else None
        system = (build_system(graph, samples, lap) if red is None
                  else build_reduced_system(graph, red, samples, lap))
        method = self._method(system)
        if method == "multigrid":
            self.multigrid(prog)  # per graph; timed as solver_setup, never as solve
        if red is not None and preview_values is not None and not preview_nodes:
            sink = preview_values

            def preview_values(it: int, node_values: np.ndarray) -> None:
                sink(it, red.scatter(node_values))
        prog.report("solve", 0.0, f"solving {len(constraints)} influence function(s)")
        t0 = time.perf_counter()
        s = self.settings
        ordered = None
        built = self._key() in self._multigrid
        if method == "multigrid":
            result, values, ordered = self._multigrid_solve(
                system, constraints, warm_start, preview, preview_values, preview_interval, prog)
        elif method == AUTO_SOLVER:
            result, values = self._jacobi_first(system, constraints, warm_start, preview,
                                                preview_values, preview_interval, prog)
        else:
            preview = _preview_callback(lambda x: x, system.scatter, preview, preview_values,
                                        preview_interval)
            x0 = self._warm_start(system, constraints) if warm_start else None
            result = solve(system.matrix, system.rhs, s.solver, s.tol, s.maxiter, x0, preview,
                           prog)
            values = system.scatter(result.solution)
        seconds = time.perf_counter() - t0
        if method == AUTO_SOLVER and not built and self._key() in self._multigrid:
            seconds -= self.timings["solver_setup"]  # built after Jacobi: timed as set-up
        np.clip(values, 0.0, 1.0, out=values)  # exact solution lies in [0, 1]
        names = [c.name for c in constraints]
        inf = (Influence(values, names, system, result) if red is None
               else Influence(red.scatter(values), names, system, result, values))
        prog.check()  # a solve cancelled at the last moment changes nothing
        self.timings["solve"] = seconds
        self._last = _LastSolve(inf, self._key(), ordered)
        prog.report("solve", 1.0, "solved")
        return inf

    def _method(self, system: InfluenceSystem | ReducedSystem) -> str:
        """The solve this system gets: the setting, or for ``auto`` the multigrid on a
        large system and otherwise ``auto`` (Jacobi first, see ``_jacobi_first``)."""
        s = self.settings.solver
        if s != AUTO_SOLVER:
            self.solver_choice = None
            return s
        if len(system.kept) > JACOBI_MAX_NODES:
            self.solver_choice = SolverChoice(
                "multigrid", 0, f"{len(system.kept)} nodes > {JACOBI_MAX_NODES}")
            return "multigrid"
        return AUTO_SOLVER

    def _jacobi_first(self, system: InfluenceSystem | ReducedSystem, constraints,
                      warm_start: bool, preview, preview_values, preview_interval: float,
                      prog) -> tuple[SolveResult, np.ndarray]:
        """Jacobi-CG on all columns within the multigrid's cost (``JacobiBudget``);
        if it stops short, the multigrid continues from its iterate to the same
        tolerance. Returns the result and the (C, N) influences."""
        s = self.settings
        built = self._key() in self._multigrid
        budget = JacobiBudget(0.0 if built else MULTIGRID_FIXED_SECONDS)
        x0 = self._warm_start(system, constraints) if warm_start else None
        callback = _preview_callback(lambda x: x, system.scatter, preview, preview_values,
                                     preview_interval)
        result = solve(system.matrix, system.rhs, "jacobi", s.tol, s.maxiter, x0, callback,
                       prog, stop=budget)
        jacobi_iterations = int(result.iterations.max())
        if result.converged:
            self.solver_choice = SolverChoice("jacobi", jacobi_iterations, "converged")
            return result, system.scatter(result.solution)
        self.multigrid(prog)
        result, values, _ = self._multigrid_solve(
            system, constraints, False, preview, preview_values, preview_interval, prog,
            start_kept=result.solution)
        self.solver_choice = SolverChoice("multigrid", jacobi_iterations,
                                          budget.reason or "Jacobi reached maxiter")
        return result, values

    def _multigrid_solve(self, system: InfluenceSystem, constraints, warm_start: bool,
                         preview, preview_values, preview_interval: float, prog,
                         start_kept: np.ndarray | None = None):
        """The cached multigrid on the full sample set, in its own (RCM) order.

        Unpainted components have a zero right-hand side and start, so CG
        leaves them exactly at 0 and the residual equals the kept system's.
        Right-hand side and result stay in the solver's order, and the
        multigrid warm-starts from the last solution by constraint name,
        so a stroke pays no permutation of (N, C) blocks (nor the product of
        A with its start), and a preview only the gather it shows. Returns
        the result, the (C, N) influences and the solution to keep.
        ``start_kept``: a start on the system's kept rows (another solver's iterate);
        the solve then keeps no labelled solution.
        """
        mg = self.multigrid(prog)
        n, n_c = system.n_samples, system.n_constraints
        position = mg.from_order_index()
        if isinstance(system, ReducedSystem):  # every node has a row: gathers in solver order
            paint = np.take(system.paint, mg.perm)
            rhs = mg.to_order(np.ascontiguousarray(system.node_rhs, dtype=np.float64))
        else:
            paint = np.zeros(n)
            rhs = np.zeros((n, n_c))
            for c, con in enumerate(constraints):
                rows_c = position[con.samples]
                paint[rows_c] = 1.0
                rhs[rows_c, c] = 1.0
        kept_index = None if len(system.kept) == n else system.kept
        on_iteration = _ordered_previews(mg, kept_index, preview, preview_values,
                                         preview_interval)
        s = self.settings
        if start_kept is not None:
            start_full = np.zeros((n, n_c))
            start_full[position[system.kept]] = start_kept
            result = mg.solve(paint, rhs, s.tol, s.maxiter, start_full, on_iteration, prog,
                              ordered=True)
            solved = None
        else:
            last = self._last
            start = (last.ordered if warm_start and last is not None
                     and last.graph == self._key() else None)
            result, solved = mg.solve_labelled(paint, rhs, [c.name for c in constraints],
                                               start, s.tol, s.maxiter, on_iteration, prog,
                                               ordered=True)
        full = mg.from_order(result.solution)
        result.solution = full if kept_index is None else rows(full, kept_index)
        return result, np.ascontiguousarray(full.T), solved

    def _warm_start(self, system: InfluenceSystem, constraints) -> np.ndarray | None:
        """Previous influences of constraints with the same name, where shapes allow."""
        last = self.last_influence()
        values = None if last is None else (
            last.values if last.node_values is None else last.node_values)
        if values is None or values.shape[1] != system.n_samples:
            return None
        x0 = np.zeros_like(system.rhs)
        for c, con in enumerate(constraints):
            if con.name in last.names:
                x0[:, c] = values[last.names.index(con.name), system.kept]
        return x0

    def apply(self, constraints: Sequence[Constraint], influence: Influence,
              in_place: bool = False) -> np.ndarray:
        """Edited parameters: e_i = sum_c g_c u_ci applied; no solve.

        ``in_place`` edits the dataset's own parameter array (when it is
        writeable float64), for a batch run that no longer needs the original:
        it saves a second (N, P) array and its page faults.
        """
        t0 = time.perf_counter()
        params = self.dataset.params
        reuse = in_place and params.dtype == np.float64 and params.flags.writeable
        plan = EditPlan(self.model, constraints)
        out = plan.apply(params, influence.values, out=params if reuse else None)
        self.timings["edit"] = time.perf_counter() - t0
        return out

    def run(
        self, constraints: Sequence[Constraint], progress: Progress | None = None,
        in_place: bool = False,
    ) -> tuple[MaterialDataset, Influence, dict]:
        """The batch path: edited dataset, influence and a report (see ``apply``)."""
        influence = self.influence(constraints, progress=progress)
        edited = self.dataset.with_params(self.apply(constraints, influence, in_place))
        return edited, influence, self.report(influence)

    def report(self, influence: Influence) -> dict:
        graph = self.graph()
        system, result = influence.system, influence.result
        return {
            "samples": self.dataset.n_samples,
            "reduction": self.reduction_report(),
            "model": self.model.name,
            "nnz_A": graph.nnz_system,
            "components": graph.n_components,
            "components_without_constraints": int(len(system.unconstrained_components)),
            "unchanged_samples": system.unconstrained_samples,
            "hint": graph.hint(),
            "graph": {
                "neighbors": graph.settings.neighbors, "alpha": graph.settings.alpha,
                "transfer": graph.settings.transfer, **graph.stats,
            },
            "feature_transform": self.settings.feature_transform,
            "solver": self.settings.solver,
            "solver_used": self._choice_report(),
            "tol": self.settings.tol,
            "timings": {k: round(v, 6) for k, v in self.timings.items()
                        if k in ("distinct", "features", "reduction", "graph", "solver_setup",
                                 "solve", "edit")},
            "constraints": [
                {
                    "name": name,
                    "samples": len(system.constraint_samples[c]),
                    "nodes": int(np.count_nonzero(system.rhs[:, c])),
                    "iterations": int(result.iterations[c]),
                    "relative_residual": float(result.residuals[c]),
                }
                for c, name in enumerate(influence.names)
            ],
            "converged": result.converged,
        }


    def _choice_report(self) -> dict | None:
        """What ``auto`` chose in the last solve (None for a solver set by name)."""
        c = self.solver_choice
        return None if c is None else {"solver": c.solver,
                                       "jacobi_iterations": c.jacobi_iterations,
                                       "reason": c.reason}

    def reduction_report(self) -> dict:
        """Samples, distinct appearances, nodes, ratio and tolerance of the graph."""
        n = self.dataset.n_samples
        if not self.reduced:
            return {"samples": n, "distinct_appearances": None, "nodes": n,
                    "reduction_ratio": 1.0, "tolerance": None, "enabled": False}
        return {**self.reduction().stats(), "enabled": True}


def _preview_callback(on_kept, on_all, inner, sink, interval: float):
    """The CG callback that turns solver iterates into what callers see.

    ``inner`` gets every iterate on the kept samples (``on_kept(x)``);
    ``sink`` gets (C, N) influences over all samples (``on_all(x)``), at most
    every ``interval`` seconds. The throttle runs before the conversion, so a
    skipped preview costs nothing.
    """
    if inner is None and sink is None:
        return None
    last = [-np.inf]

    def on_iteration(it: int, x: np.ndarray, residuals: np.ndarray) -> None:
        if inner is not None:
            inner(it, on_kept(x), residuals)
        if sink is None:
            return
        now = time.perf_counter()
        if now - last[0] < interval:
            return
        last[0] = now
        values = on_all(x)
        np.clip(values, 0.0, 1.0, out=values)
        sink(it, values)

    return on_iteration


def _ordered_previews(mg: LaplacianMultigrid, kept_index, inner, sink, interval: float):
    """Previews of the multigrid path, whose iterates are in the solver's order."""
    if kept_index is None:
        def on_kept(x):
            return mg.from_order(x)
    else:
        positions = mg.from_order_index()[kept_index]

        def on_kept(x):
            return rows(x, positions)

    return _preview_callback(on_kept, mg.from_order_transposed, inner, sink, interval)
