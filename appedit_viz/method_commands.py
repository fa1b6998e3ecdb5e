"""The command line's propagation methods: ``propagate --method`` and ``compare``.

Kept apart from ``cli.py`` so the commands of the paper's Sec. 7
comparisons stay in one place; ``cli.py`` only adds their flags and
sub-command.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING

from appedit_viz.core.errors import InputError

if TYPE_CHECKING:  # imported where used: the parser's flags need none of them
    import numpy as np

    from appedit_viz.core.methods.base import PropagationMethod
    from appedit_viz.core.propagation import Propagator


def add_method_flags(p) -> None:
    p.add_argument("--method", help="propagation method (default appwand; see "
                                    "`appedit-viz plugins`, docs/methods.md)")
    p.add_argument("--method-option", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting of the method, e.g. samples=200 (repeatable)")


def method_from_args(args) -> PropagationMethod | None:
    """The method of ``--method``/``--method-option``, or None for the default path."""
    from appedit_viz.plugins import propagation_method

    if args.method is None and not args.method_option:
        return None
    return propagation_method(args.method or "appwand", args.method_option)


def run_with_method(prop: Propagator, method: PropagationMethod, constraints, progress):
    """The batch path through ``method``: edited dataset, influence and a report."""
    inf = method.influence(prop, constraints, progress)
    edited = prop.dataset.with_params(prop.apply(constraints, inf, in_place=True))
    if inf.native is not None:
        report = prop.report(inf.native)
    else:
        report = {"samples": prop.dataset.n_samples, "model": prop.model.name,
                  "constraints": [{"name": n, "samples": int(len(c.samples))}
                                  for n, c in zip(inf.names, constraints, strict=True)]}
    report["method"] = {"name": inf.method, "settings": inf.settings,
                        "seconds": round(inf.seconds, 6), "details": inf.details}
    return edited, inf, report


def print_method_summary(report: dict, out) -> None:
    m = report["method"]
    settings = ", ".join(f"{k}={v}" for k, v in m["settings"].items()) or "no options"
    print(f"{report['samples']} samples, method {m['name']} ({settings}): {m['seconds']:.2f} s")
    print(f"wrote {out}")


# -- compare --------------------------------------------------------------------------
def add_compare_parser(sub) -> None:
    p = sub.add_parser("compare", help="run several propagation methods on the same strokes "
                                       "and score them (the paper's Sec. 7)")
    p.add_argument("input")
    p.add_argument("--edits", required=True, help="EDITS.json: the constraints")
    p.add_argument("--methods", required=True, help="comma-separated, e.g. appwand,kmeans")
    p.add_argument("--labels", help="ground-truth labels (.npy, one int per sample); "
                                    "default: the input's 'labels' array if it has one")
    p.add_argument("--max-blend", type=float, default=0.02,
                   help="score samples whose 'blend' is at most this (default 0.02)")
    p.add_argument("--method-option", action="append", default=[], metavar="METHOD.KEY=VALUE",
                   help="a setting of one method, e.g. appprop.samples=200 (repeatable)")
    p.add_argument("--out", required=True, help="REPORT.json; PNGs are written beside it")
    p.set_defaults(func=cmd_compare)


def parse_methods(names: str, options: list[str]) -> list[PropagationMethod]:
    from appedit_viz.plugins import propagation_method

    wanted = [n.strip() for n in names.split(",") if n.strip()]
    if not wanted:
        raise InputError("--methods names no method")
    if len(set(wanted)) != len(wanted):
        raise InputError(f"--methods names a method twice: {names}")
    per: dict[str, list[str]] = {n: [] for n in wanted}
    for opt in options:
        name, dot, rest = opt.partition(".")
        if not dot or name not in per:
            raise InputError(f"--method-option {opt!r} must be METHOD.KEY=VALUE with METHOD "
                             f"one of {', '.join(wanted)}")
        per[name].append(rest)
    return [propagation_method(n, per[n]) for n in wanted]


def cmd_compare(args) -> int:
    from appedit_viz.analysis.method_images import influence_image, write_png
    from appedit_viz.core.atomic import check_writable, write_text_atomic
    from appedit_viz.core.editfile import load_edit_file
    from appedit_viz.core.methods.compare import run_methods
    from appedit_viz.core.propagation import Propagator
    from appedit_viz.materials import load_material

    methods = parse_methods(args.methods, args.method_option)  # before any loading
    out = Path(args.out)
    check_writable(out)
    if not 0 <= args.max_blend <= 1:
        raise InputError(f"--max-blend must be in [0, 1], got {args.max_blend}")
    dataset, model = load_material(args.input)
    constraints = load_edit_file(args.edits, model, dataset.n_samples).constraints
    labels = load_labels(args.labels, dataset)
    blend = dataset.extras.get("blend")
    for m in methods:
        try:
            m.check(dataset.n_samples, constraints)
        except InputError as err:
            raise err.with_path(args.edits if "constraint" in err.problem else args.input) \
                from None
    prop = Propagator(dataset, model)
    runs = run_methods(methods, prop, constraints, labels, blend, args.max_blend)
    report = {"input": str(args.input), "edits": str(args.edits), "samples": dataset.n_samples,
              "features_seconds": round(prop.timings.get("features", 0.0), 6),
              "labels": "given" if args.labels else ("input" if labels is not None else None),
              "methods": []}
    for run in runs:
        row = run.summary()
        row["images"] = {}
        for c, name in enumerate(run.influence.names):
            png = out.with_name(f"{out.stem}.{run.influence.method}.{_slug(name)}.png")
            write_png(png, influence_image(dataset, run.influence.values[c]))
            row["images"][name] = png.name
        report["methods"].append(row)
    write_text_atomic(out, json.dumps(report, indent=2) + "\n")
    for row in report["methods"]:
        s = row["scores"]
        score_text = (f", worst class {s['worst_class']} {s['worst_accuracy']:.3f}, "
                      f"overall {s['accuracy']:.3f}" if s and s["accuracy"] is not None else "")
        print(f"{row['method']:14s} prepare {row['prepare_seconds']:7.2f} s, strokes "
              f"{row['seconds']:7.2f} s, {row['peak_memory_mb']:8.1f} MB{score_text}")
    print(f"wrote {out}")
    return 0


def load_labels(path, dataset) -> np.ndarray | None:
    import numpy as np

    if path is None:
        labels = dataset.extras.get("labels")
        return None if labels is None else np.asarray(labels).ravel()
    try:
        labels = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise InputError(f"cannot read labels ({type(err).__name__}: {err})", path) from None
    labels = np.asarray(labels).ravel()
    if labels.size != dataset.n_samples:
        raise InputError(f"{labels.size} labels for {dataset.n_samples} samples", path)
    if not np.issubdtype(labels.dtype, np.integer):
        raise InputError(f"labels must be integers, got {labels.dtype}", path)
    return labels


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-") or "constraint"


def method_names() -> list[str]:
    from appedit_viz.plugins import REGISTRY

    return REGISTRY.names("method")
