"""The headless command line, over the core and the plugins only.

Every command turns bad input into one line on stderr naming the file and the
problem, and exit status 2; outputs are written atomically, so a failure or
Ctrl+C leaves no half-written file.

Building the parser imports no numpy and no plugin: the core, the formats and
the plugins are imported inside the commands that use them, so ``gui`` reaches
its splash, and ``--help`` its text, without them.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from appedit_viz import __version__
from appedit_viz.core.choices import (
    DEFAULT_TOL,
    DEFAULT_TOLERANCE,
    DEFAULT_TRANSFORM,
    KNN_BACKENDS,
    ONE_SHOT_SOLVER,
    SOLVERS,
    TRANSFORMS,
)
from appedit_viz.core.errors import Cancelled, InputError
from appedit_viz.method_commands import add_compare_parser, add_method_flags

if TYPE_CHECKING:
    from appedit_viz.core.propagation import PropagationSettings

EXIT_INPUT = 2


class ProgressPrinter:
    """Progress lines on stderr, at most a few per second per stage.

    A new step of a stage (its message starts with another word) prints at once;
    the same step with new numbers ("iteration 12, residual ...") at most every 0.5 s.
    """

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self._last: dict[str, float] = {}
        self._message: dict[str, str] = {}

    def __call__(self, stage: str, fraction: float, message: str) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        new_message = _first_word(message) != _first_word(self._message.get(stage, ""))
        if new_message or fraction >= 1.0 or now - self._last.get(stage, 0.0) > 0.5:
            print(f"[{stage}] {100 * fraction:5.1f}% {message}", file=sys.stderr, flush=True)
            self._last[stage] = now
            self._message[stage] = message


def _first_word(message: str) -> str:
    return message.split(maxsplit=1)[0] if message.strip() else ""


# -- commands -------------------------------------------------------------------
def cmd_propagate(args) -> int:
    import numpy as np

    from appedit_viz.core.atomic import check_writable, write_text_atomic
    from appedit_viz.core.editfile import load_edit_file
    from appedit_viz.core.interchange import write_arrays_npz
    from appedit_viz.core.propagation import Propagator
    from appedit_viz.materials import load_material, save_material
    from appedit_viz.method_commands import (
        method_from_args,
        print_method_summary,
        run_with_method,
    )
    from appedit_viz.plugins import format_for

    writer = format_for(args.out, writing=True)  # fail now, not after the solve
    check_writable(args.out, folder_ok="" in writer.extensions)
    for extra in (args.influence, args.report):
        if extra:
            check_writable(extra)
    method = method_from_args(args)  # a bad method or setting fails before loading
    warm = _start_numba()
    t_read = time.perf_counter()
    dataset, model = load_material(args.input)
    edit_file = load_edit_file(args.edits, model, dataset.n_samples)
    t_read = time.perf_counter() - t_read
    file_settings = edit_file.settings
    settings = _settings(args, file_settings, Path(args.edits))
    prop = Propagator(dataset, model, settings)
    printer = ProgressPrinter(args.quiet)
    preload = None
    try:
        if method is None:
            preload = _preload_solver(prop, printer)
            edited, influence, report = prop.run(edit_file.constraints, printer,
                                                 in_place=True)  # the input is not needed after
        else:
            edited, influence, report = run_with_method(prop, method, edit_file.constraints,
                                                        printer)
    except InputError as err:
        raise err.with_path(args.input) from None
    finally:
        for thread in (warm, preload):
            if thread is not None:
                thread.join()
    t_write = time.perf_counter()
    save_material(args.out, edited)
    if args.influence:
        write_arrays_npz(args.influence, influence=influence.values.astype(np.float32),
                         names=np.array(influence.names))
    if args.report:
        report["files"] = {"read_seconds": round(t_read, 6),
                           "write_seconds": round(time.perf_counter() - t_write, 6)}
        write_text_atomic(args.report, json.dumps(report, indent=2) + "\n")
    if method is None or influence.native is not None:
        _print_summary(report, args.out)
    else:
        print_method_summary(report, args.out)
    return 0


def _start_numba():
    """Import numba and load one solver kernel from its cache in a helper thread while
    the input is read: numba's import and its first load (its registries, about 0.5 s
    each) would otherwise land in the features, whose compiled BRDF kernels and the
    solve's need them. Returns the thread (joined by the caller)."""
    import threading

    def load() -> None:
        try:
            import numpy as np

            from appedit_viz.core import kernels

            kernels.jit().column_dots(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1))
        except Exception:  # noqa: BLE001  (whoever needs the kernels loads them and reports)
            pass

    thread = threading.Thread(target=load, name="load-numba", daemon=True)
    thread.start()
    return thread


def _preload_solver(prop, progress):
    """Load the solve's compiled kernels in a helper thread while the graph is built.

    The kernels (numba, and pyamg for the multigrid) load on first use, after the
    graph; loaded here they overlap the graph build's single-threaded stretches (tree
    build, symmetrisation), where a core is idle. Known once the nodes are: the
    multigrid's set-up loads every kernel, a Jacobi solve only the module. A failure
    here is left for the solve to report. Returns the thread (joined by the caller).
    """
    import threading

    from appedit_viz.core.choices import AUTO_SOLVER
    from appedit_viz.core.solvers.adaptive import JACOBI_MAX_NODES

    solver = prop.settings.solver
    if solver not in ("multigrid", AUTO_SOLVER, "jacobi"):
        return None
    nodes = prop.reduction(progress).n_nodes if prop.reduced else prop.dataset.n_samples
    multigrid = solver == "multigrid" or (solver == AUTO_SOLVER and nodes > JACOBI_MAX_NODES)

    def load() -> None:
        try:
            from appedit_viz.core import kernels

            if multigrid:
                import pyamg.aggregation.aggregate  # noqa: F401  (what the set-up imports)

                kernels.compiled()
            else:
                kernels.jit()
        except Exception:  # noqa: BLE001  (the solve loads them again and reports)
            pass

    thread = threading.Thread(target=load, name="preload-kernels", daemon=True)
    thread.start()
    return thread


SETTING_TYPES = {"neighbors": int, "alpha": float, "transfer": str, "sigma": float,
                 "solver": str, "tol": float, "features": str, "tolerance": float}


def _settings(args, file_settings: dict, source: Path) -> PropagationSettings:
    """Command-line flags override the edit file, which overrides defaults.

    Values are type-checked strictly (``true`` is not a neighbour count) and a
    bad value is blamed on where it came from: the flag or the edit file.
    """
    from appedit_viz.core.graph import GraphSettings
    from appedit_viz.core.propagation import PropagationSettings
    from appedit_viz.core.reduction import ReductionSettings
    from appedit_viz.core.solvers import solver_name

    origin: dict[str, tuple[object, str, Path | None]] = {}
    for name in SETTING_TYPES:
        if getattr(args, name, None) is not None:
            origin[name] = (getattr(args, name), f"--{name}", None)
        elif name in file_settings:
            origin[name] = (file_settings[name], f"'{name}'", source)

    def pick(name, default):
        if name not in origin:
            return default
        raw, label, path = origin[name]
        kind = SETTING_TYPES[name]
        numeric = isinstance(raw, int | float) and not isinstance(raw, bool)
        ok = {int: isinstance(raw, int) and not isinstance(raw, bool),
              float: numeric, str: isinstance(raw, str)}[kind]
        if not ok:
            raise InputError(f"{label} must be {kind.__name__ if kind is not float else 'a number'}"
                             f", got {raw!r}", path)
        return kind(raw)

    def blame(err: ValueError, name: str):
        _, label, path = origin.get(name, (None, name, None))
        return InputError(f"{label}: {err}", path)

    try:
        graph = GraphSettings(
            neighbors=pick("neighbors", 10), alpha=pick("alpha", 0.0),
            transfer=pick("transfer", "gaussian"), sigma=pick("sigma", 1.0),
            knn=getattr(args, "knn", None) or "auto",
        )
    except ValueError as err:
        raise blame(err, str(err).split()[0]) from None
    try:
        solver = solver_name(pick("solver", ONE_SHOT_SOLVER))
    except ValueError as err:
        raise blame(err, "solver") from None
    tol = pick("tol", DEFAULT_TOL)
    if not 0 < tol < 1:
        raise blame(ValueError(f"must be in (0, 1), got {tol}"), "tol")
    transform = pick("features", DEFAULT_TRANSFORM)
    if transform not in TRANSFORMS:
        raise blame(ValueError(f"unknown feature transform '{transform}' "
                               f"(choose {' or '.join(TRANSFORMS)})"), "features")
    try:
        reduction = ReductionSettings(tolerance=pick("tolerance", DEFAULT_TOLERANCE),
                                      enabled=not getattr(args, "per_sample", False),
                                      spacing_cap="tolerance" not in origin)
    except ValueError as err:
        raise blame(err, "tolerance") from None
    return PropagationSettings(graph=graph, solver=solver, tol=tol, feature_transform=transform,
                               reduction=reduction)


def _reduction_line(red: dict) -> str:
    """Samples, distinct appearances, nodes, ratio and tolerance, on one line."""
    if not red.get("enabled"):
        return f"reduction off: {red['samples']} samples are the graph's nodes"
    requested = red.get("requested_tolerance", red["tolerance"])
    capped = (f", capped from {requested:g} by the spacing of the distinct rows"
              if requested != red["tolerance"] else "")
    return (f"{red['samples']} samples, {red['distinct_appearances']} distinct appearances, "
            f"{red['nodes']} nodes (ratio {red['reduction_ratio']:.4g}, "
            f"tolerance {red['tolerance']:g}{capped})")


def _solver_line(report: dict) -> str:
    """The solver that ran (for ``auto``: which one finished, and why)."""
    used = report.get("solver_used")
    if not used:
        return f"solver {report['solver']}, relative residual {report['tol']:g}"
    after = (f" after {used['jacobi_iterations']} Jacobi iterations"
             if used["solver"] == "multigrid" and used["jacobi_iterations"] else "")
    return (f"solver {report['solver']}: {used['solver']}{after} ({used['reason']}), "
            f"relative residual {report['tol']:g}")


def _print_summary(report: dict, out) -> None:
    t = report["timings"]
    print(_reduction_line(report["reduction"]))
    print(f"{report['samples']} samples, nnz(A) = {report['nnz_A']}, "
          f"{report['components']} component(s), "
          f"{report['components_without_constraints']} without constraints "
          f"({report['unchanged_samples']} samples left unchanged)")
    if report.get("hint"):
        print(f"note: {report['hint']}")
    print(_solver_line(report))
    for c in report["constraints"]:
        print(f"  {c['name']}: {c['samples']} painted, {c['iterations']} iterations, "
              f"relative residual {c['relative_residual']:.2e}")
    print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    print(f"wrote {out}")


def cmd_graph(args) -> int:
    from appedit_viz.core.propagation import Propagator
    from appedit_viz.materials import load_material

    dataset, model = load_material(args.input)
    settings = _settings(args, {}, Path(args.input))
    prop = Propagator(dataset, model, settings)
    graph = prop.graph(ProgressPrinter(args.quiet))
    stats = {**graph.stats, "samples": dataset.n_samples, "nnz_A": graph.nnz_system,
             "reduction": prop.reduction_report(),
             "timings": {k: round(v, 4) for k, v in prop.timings.items()}}
    if args.json:
        print(json.dumps(stats, indent=2))
        return 0
    print(f"samples            {stats['samples']}")
    print(f"reduction          {_reduction_line(stats['reduction'])}")
    print(f"nnz(A)             {stats['nnz_A']}")
    print(f"degree min/mean/max {stats['degree_min']} / {stats['degree_mean']:.2f} / "
          f"{stats['degree_max']}")
    print(f"max in-degree      {stats['in_degree_max']}")
    print(f"components         {stats['components']} (smallest {stats['smallest_component']}, "
          f"largest {stats['largest_component']})")
    print(f"k-th neighbour distance median {stats['kth_distance_median']:.4f}, "
          f"99.9% {stats['kth_distance_p999']:.4f}")
    print(f"distinct {'nodes' if prop.reduced else 'rows '}     {stats['distinct']} "
          f"(most copies of one: {stats['most_copies']})")
    hint = graph.hint()
    if hint:
        print(f"note: {hint}")
    print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in prop.timings.items()))
    return 0


def cmd_info(args) -> int:
    from appedit_viz.core.propagation import Propagator
    from appedit_viz.materials import load_material

    with warnings.catch_warnings(record=True):  # the format's warnings are in its metadata
        warnings.simplefilter("always")
        dataset, model = load_material(args.input)
    print(f"file        {args.input}")
    print(f"model       {model.name} ({model.description})")
    print(f"samples     {dataset.n_samples}")
    print(f"frames      {dataset.n_frames}")
    layout = (f"grid {dataset.grid_shape[0]} x {dataset.grid_shape[1]}" if dataset.grid_shape
              else f"mesh, {len(dataset.faces)} faces" if dataset.faces is not None
              else "points")
    print(f"layout      {layout}")
    print("parameters  name      group   min        max        valid range")
    for j, p in enumerate(model.parameters()):
        col = dataset.params[:, j]
        print(f"            {p.name:9s} {p.group:7s} {col.min():<10.4g} {col.max():<10.4g} "
              f"[{p.low:g}, {p.high:g}]")
    if dataset.extras:
        print(f"extras      {', '.join(sorted(dataset.extras))}")
    settings = _settings(args, {}, Path(args.input))
    prop = Propagator(dataset, model, settings)
    print(f"appearances {_reduction_line(prop.reduction_report())}")
    _print_metadata(dataset.metadata)
    return 0


def _print_metadata(meta: dict) -> None:
    """What the format said about materials, sources and skipped files (``metadata``)."""
    materials = meta.get("materials") or ()
    if materials:
        print(f"materials   {len(materials)}: " + "; ".join(str(m) for m in materials))
    for i, line in enumerate(meta.get("provenance") or ()):
        print(f"{'sources' if i == 0 else '':12s}{line}")
    for name in meta.get("unused_files") or ():
        print(f"warning: {name} was not used")
    for message in meta.get("warnings") or ():
        print(f"warning: {message}")


def cmd_demo(args) -> int:
    from appedit_viz.core.atomic import check_writable
    from appedit_viz.materials import check_material, save_material
    from appedit_viz.plugins import demo_generator, format_for

    writer = format_for(args.out, writing=True)
    check_writable(args.out, folder_ok="" in writer.extensions)
    make = demo_generator(args.name)
    options = {}
    if args.seed is not None:
        options["seed"] = args.seed
    if args.size is not None:
        options["size"] = args.size
    dataset = make(**options)
    check_material(dataset)
    save_material(args.out, dataset)
    print(f"wrote {args.out}: demo '{args.name}', {dataset.n_samples} samples, "
          f"model {dataset.model}")
    return 0


def cmd_plugins(args) -> int:
    from appedit_viz.plugins import REGISTRY

    rows = REGISTRY.info()
    print(f"{'kind':7s} {'name':14s} {'package':22s} {'version':9s} entry point")
    for r in rows:
        status = f"  FAILED: {r.error}" if r.error else ""
        print(f"{r.kind:7s} {r.name:14s} {r.distribution:22s} {r.version:9s} {r.target}{status}")
    return 0


def cmd_gui(args) -> int:
    """Open the main window (the GUI lives in appedit_viz.qt, imported only here)."""
    try:
        from appedit_viz.qt.launch import run_gui
    except ImportError as err:
        hint = "install with: pip install -e '.[gui]'"
        raise InputError(f"the GUI cannot start: {err} ({hint})") from None
    return run_gui(
        path=getattr(args, "input", None), session=getattr(args, "session", None),
        layout=getattr(args, "layout", None), screenshot=getattr(args, "screenshot", None),
    )


def cmd_warm_up(args) -> int:
    """Compile the neighbour search and the solver kernels now (numba caches them per
    machine), so that no first run pays for it."""
    from appedit_viz.core.kernels import compiled as solver_kernels
    from appedit_viz.core.knn import warm_up

    t0 = time.perf_counter()
    compiled = warm_up(ProgressPrinter(args.quiet))
    state = "compiled" if compiled else "already compiled"
    print(f"neighbour search {state} ({time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    solver_kernels()
    print(f"solver kernels ready ({time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    shaded = _warm_shading()
    print(f"fused shading of {', '.join(shaded) or 'no model'} ready "
          f"({time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    featured = _warm_features()
    print(f"compiled features of {', '.join(featured) or 'no model'} ready "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0


def _warm_features() -> list[str]:
    """Compile the BRDF models' feature kernels (``feature_rows``); their names."""
    from appedit_viz.core.features import warm_compiled
    from appedit_viz.plugins import REGISTRY, brdf_model

    return [name for name in REGISTRY.names("brdf") if warm_compiled(brdf_model(name))]


def _warm_shading() -> list[str]:
    """Compile the BRDF models' fused shading passes (``srgb8_rows``); their names."""
    from appedit_viz.plugins import REGISTRY, brdf_model
    from appedit_viz.render.shading import prepare_shading

    return [name for name in REGISTRY.names("brdf") if prepare_shading(brdf_model(name))]


def cmd_headless_demo(args) -> int:
    """Propagate the built-in demo and print the report (the run command's fallback)."""
    from appedit_viz.demo_session import run_headless_demo

    return run_headless_demo(args.out_dir)


# -- parser ---------------------------------------------------------------------
def _graph_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--neighbors", type=int, help="neighbours per sample (default 10)")
    p.add_argument("--alpha", type=float, help="locality in space and time, 0..1 (default 0)")
    p.add_argument("--transfer", choices=["gaussian", "constant"], help="edge transfer function")
    p.add_argument("--sigma", type=float, help="width of the gaussian transfer (default 1)")
    p.add_argument("--knn", choices=KNN_BACKENDS, help="neighbour search backend (default auto)")
    p.add_argument("--features", choices=TRANSFORMS,
                   help="feature transform: linear, rho sqrt(cos), the paper's distance "
                        "(default), or sqrt, sqrt(rho cos) (docs/algorithm.md)")
    _reduction_flags(p)


def _reduction_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tolerance", type=float,
                   help=f"appearances closer than this (feature units, diameter 1) share a "
                        f"graph node; 0 merges identical ones only (default "
                        f"{DEFAULT_TOLERANCE:g}, at most a fifth of the distinct rows' "
                        f"spacing; a value given here is used as it is)")
    p.add_argument("--per-sample", action="store_true",
                   help="no appearance reduction: one graph node per sample (the plain "
                        "pipeline; slow and copy-sensitive on texture sets)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="appedit-viz",
        description="Appearance-driven editing of spatially- and time-varying materials.",
    )
    parser.add_argument("--version", action="version", version=f"appedit-viz {__version__}")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    sub = parser.add_subparsers(dest="command")

    p = sub.add_parser("propagate", help="propagate painted edits to similar samples")
    p.add_argument("input")
    p.add_argument("--edits", required=True, help="EDITS.json: constraints and their edits")
    p.add_argument("--out", required=True, help="edited material")
    p.add_argument("--influence", help="write the influence functions (.npz)")
    p.add_argument("--report", help="write a JSON report")
    _graph_flags(p)
    p.add_argument("--solver", metavar="{" + ",".join(SOLVERS) + "}",
                   help="auto (default): Jacobi-preconditioned CG, handing over to the "
                        "multigrid when that is cheaper (large or slowly converging "
                        "graphs); multigrid: CG preconditioned by the multigrid kept per "
                        "graph (the application's); pyamg: by pyamg's, rebuilt per solve; "
                        "jacobi: Jacobi-preconditioned CG (the paper's); direct: sparse LU")
    p.add_argument("--tol", type=float, help=f"relative residual (default {DEFAULT_TOL:g})")
    add_method_flags(p)
    p.set_defaults(func=cmd_propagate)
    add_compare_parser(sub)

    p = sub.add_parser("graph", help="appearance-graph statistics (the paper's Table 1)")
    p.add_argument("input")
    _graph_flags(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_graph)

    p = sub.add_parser("info", help="describe a material file")
    p.add_argument("input")
    _reduction_flags(p)
    p.add_argument("--alpha", type=float, help="locality used for the node count (default 0)")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("demo", help="write a built-in demo material")
    p.add_argument("name")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int)
    p.add_argument("--size", type=int)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("plugins", help="list installed plugins and their versions")
    p.set_defaults(func=cmd_plugins)

    p = sub.add_parser("open", help="open a material in the application")
    p.add_argument("input")
    p.set_defaults(func=cmd_gui)

    p = sub.add_parser("gui", help="open the application (optionally take a screenshot and exit)")
    p.add_argument("input", nargs="?", help="material file (default: the built-in demo)")
    p.add_argument("--session", help="session file to restore")
    p.add_argument("--layout", help="named layout or layout file")
    p.add_argument("--screenshot", help="save a screenshot of the whole window here and exit")
    p.set_defaults(func=cmd_gui)

    p = sub.add_parser("warm-up", help="compile the approximate neighbour search once (set-up)")
    p.set_defaults(func=cmd_warm_up)

    p = sub.add_parser("headless-demo", help="propagate the built-in demo and print the report")
    p.add_argument("--out-dir", default=None, help="where to write the demo files")
    p.set_defaults(func=cmd_headless_demo)
    return parser


def _gui_available() -> bool:
    """A display and the GUI package: then no argument opens the window."""
    import importlib.util
    import os

    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return has_display and importlib.util.find_spec("appedit_viz.qt.app") is not None


def main(argv: list[str] | None = None) -> int:
    """The ``appedit-viz`` command. Without ``argv`` (the process's own command line)
    it is the process's last step: see ``_before_exit``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["gui" if _gui_available() else "headless-demo"]
                                 + (["-q"] if args.quiet else []))
    try:
        return args.func(args)
    except InputError as err:
        print(f"appedit-viz: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except Cancelled:
        print("appedit-viz: cancelled", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("appedit-viz: interrupted; no output was written", file=sys.stderr)
        return 130
    finally:
        if argv is None:
            _before_exit()


def _before_exit() -> None:
    """Spare the exiting interpreter its last garbage collection over every object the
    imports made (numba's and scipy's are most of them; about 0.2 s of a one-shot
    run): frozen objects are not collected, and the process's memory goes back to
    the system with it. Only for the process's own command: callers that go on
    (tests, a script calling ``main(argv)``) keep their collector as it was."""
    import gc

    gc.freeze()


if __name__ == "__main__":
    sys.exit(main())
