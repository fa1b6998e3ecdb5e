"""Sessions: the document as versioned JSON (glue-style), and back.

A session names its dataset (a file path, or ``demo:NAME`` for a built-in
demo), the painted sample indices per constraint, each constraint's name,
colour (three numbers in [0, 1]) and edits, the graph settings (neighbours,
alpha ...), the light and whatever view state the GUI adds (camera). Older
versions are migrated on load; newer ones are refused with a one-line error.
Every field is checked and unknown keys are errors (as in edit files), so a
hand-edited session fails on open with "FILE: problem", never later in a solve.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from appedit_viz.core.atomic import write_text_atomic
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import GraphSettings
from appedit_viz.core.jsonfile import read_json
from appedit_viz.core.knn import BACKENDS
from appedit_viz.core.propagation import PropagationSettings
from appedit_viz.model.document import Document

FORMAT = "appedit-viz-session"
VERSION = 1
OPTIONAL_KEYS = {"n_samples", "graph", "light", "light_intensity", "active", "view"}
TOP_KEYS = {
    0: {"format", "version", "dataset", "strokes", "edits"} | OPTIONAL_KEYS,
    1: {"format", "version", "dataset", "constraints"} | OPTIONAL_KEYS,
}
CONSTRAINT_KEYS = {"name", "colour", "samples", "edits"}
GRAPH_TYPES = {f.name: {"int": int, "float": float, "str": str}[str(f.type)]
               for f in fields(GraphSettings)}


def open_source(source: str, settings: PropagationSettings | None = None) -> Document:
    """A document for a file path or ``demo:NAME``."""
    from appedit_viz.materials import check_material, load_material
    from appedit_viz.plugins import demo_generator

    if source.startswith("demo:"):
        dataset = demo_generator(source[5:])()
        model = check_material(dataset)
    else:
        dataset, model = load_material(source)
        source = os.fspath(Path(source).resolve())
    return Document(dataset, model, source, settings)


def to_dict(doc: Document, view: dict | None = None) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "dataset": doc.source,
        "n_samples": doc.n_samples,
        "graph": asdict(doc.graph_settings),
        "light": [float(v) for v in doc.light],
        "light_intensity": float(doc.light_intensity),
        "active": int(doc.active),
        "constraints": [
            {"name": c.name, "colour": [float(v) for v in c.colour],
             "samples": c.samples.tolist(), "edits": c.edits}
            for c in doc.constraints
        ],
        "view": view or {},
    }


def save_session(path: str | os.PathLike, doc: Document, view: dict | None = None) -> None:
    write_text_atomic(path, json.dumps(to_dict(doc, view), indent=1) + "\n")


@dataclass
class SessionConstraint:
    """One checked constraint; edits are checked against the model when restored."""

    name: str | None
    colour: tuple[float, float, float] | None
    samples: np.ndarray
    edits: dict


@dataclass
class SessionData:
    """A parsed, checked session, ready to build a document from."""

    dataset: str
    graph: GraphSettings
    light: list[float]
    light_intensity: float
    active: int
    constraints: list[SessionConstraint]
    view: dict = field(default_factory=dict)
    n_samples: int | None = None


def read_session(path: str | os.PathLike) -> SessionData:
    p = Path(path)
    raw = read_json(p, "not a readable JSON session", missing="no such session file")
    try:
        return parse_session(raw, base=p.parent)
    except InputError as err:
        raise err.with_path(p) from None


def parse_session(raw: dict, base: Path | None = None) -> SessionData:
    """Check every field of a session document; InputError names the field."""
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise InputError(f"not an appedit-viz session (missing \"format\": \"{FORMAT}\")")
    version = raw.get("version")
    if not _is_int(version) or version < 0:
        raise InputError(f"bad session version {version!r}")
    if version > VERSION:
        raise InputError(f"session version {version} is newer than this program ({VERSION})")
    _check_keys(raw, TOP_KEYS[version], "the session")
    if version == 0:
        raw = _migrate_v0(raw)
    constraints = _constraints(raw.get("constraints", []))
    return SessionData(
        dataset=_dataset(raw.get("dataset"), base), graph=_graph(raw.get("graph", {})),
        light=_vector(raw.get("light", [0.3, 0.4, 0.866])),
        light_intensity=_intensity(raw.get("light_intensity", 3.0)),
        active=_active(raw.get("active", 0), len(constraints)), constraints=constraints,
        view=_view(raw.get("view")), n_samples=_n_samples(raw.get("n_samples")),
    )


def _migrate_v0(raw: dict) -> dict:
    """Version 0 kept strokes as {"strokes": {name: [indices]}} and edits by name."""
    edits = raw.get("edits", {})
    strokes = raw.get("strokes", {})
    if not isinstance(strokes, dict):
        raise InputError("version 0 'strokes' must map constraint names to sample lists")
    if not isinstance(edits, dict):
        raise InputError("version 0 'edits' must map constraint names to edits")
    unknown = set(edits) - set(strokes)
    if unknown:
        raise InputError(f"version 0 'edits' name constraints without strokes: "
                         f"{', '.join(sorted(unknown))}")
    rest = {k: v for k, v in raw.items() if k not in ("strokes", "edits")}
    return {**rest, "constraints": [
        {"name": name, "samples": samples, "edits": edits.get(name, {})}
        for name, samples in strokes.items()
    ]}


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_keys(raw: dict, known: set[str], where: str) -> None:
    unknown = set(raw) - known
    if unknown:
        raise InputError(f"{where} has unknown key(s) {', '.join(sorted(map(str, unknown)))} "
                         f"(known: {', '.join(sorted(known))})")


def _dataset(dataset, base: Path | None) -> str:
    if not isinstance(dataset, str) or not dataset:
        raise InputError("session names no dataset ('dataset' must be a path or demo:NAME)")
    if base is not None and not dataset.startswith("demo:") and not Path(dataset).is_absolute():
        dataset = os.fspath((base / dataset).resolve())
    return dataset


def _graph(raw) -> GraphSettings:
    if not isinstance(raw, dict):
        raise InputError("'graph' must be an object of graph settings")
    _check_keys(raw, set(GRAPH_TYPES), "'graph'")
    for key, value in raw.items():
        kind = GRAPH_TYPES[key]
        ok = _is_int(value) if kind is int else (
            _is_number(value) if kind is float else isinstance(value, str))
        if not ok:
            what = {int: "an integer", float: "a finite number", str: "a string"}[kind]
            raise InputError(f"'graph.{key}' must be {what}, got {value!r}")
    if raw.get("knn", "auto") not in BACKENDS:
        raise InputError(f"'graph.knn' must be one of {', '.join(BACKENDS)}, got {raw['knn']!r}")
    try:
        return GraphSettings(**raw)
    except ValueError as err:
        raise InputError(f"bad graph settings: {err}") from None


def _vector(v) -> list[float]:
    if not isinstance(v, list) or len(v) != 3 or not all(_is_number(x) for x in v):
        raise InputError(f"'light' must be a list of 3 finite numbers, got {v!r}")
    if not any(v):
        raise InputError("'light' must not be the zero vector")
    return [float(x) for x in v]


def _intensity(v) -> float:
    if not _is_number(v) or v <= 0:
        raise InputError(f"'light_intensity' must be a positive number, got {v!r}")
    return float(v)


def _active(v, n_constraints: int) -> int:
    """-1 (none) or a constraint index; -1 with constraints selects the first."""
    if not _is_int(v) or not -1 <= v < max(n_constraints, 1):
        raise InputError(f"'active' must be a constraint index in [-1, "
                         f"{max(n_constraints - 1, 0)}], got {v!r}")
    return v


def _view(v) -> dict:
    if v is not None and not isinstance(v, dict):
        raise InputError(f"'view' must be an object, got {v!r}")
    return v or {}


def _n_samples(v) -> int | None:
    if v is not None and (not _is_int(v) or v < 1):
        raise InputError(f"'n_samples' must be a positive integer, got {v!r}")
    return v


def _constraints(raw) -> list[SessionConstraint]:
    if not isinstance(raw, list):
        raise InputError("'constraints' must be a list of objects")
    out = [_constraint(c, i) for i, c in enumerate(raw)]
    _check_disjoint(out)
    return out


def _constraint(raw, i: int) -> SessionConstraint:
    where = f"constraint {i}"
    if not isinstance(raw, dict):
        raise InputError(f"{where} must be an object")
    _check_keys(raw, CONSTRAINT_KEYS, where)
    name = raw.get("name")
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise InputError(f"{where}: 'name' must be a non-empty string, got {name!r}")
    edits = raw.get("edits") or {}
    if not isinstance(edits, dict):
        raise InputError(f"{where}: 'edits' must be an object of {{parameter: {{op: value}}}}")
    return SessionConstraint(name, _colour(raw.get("colour"), where),
                             _samples(raw.get("samples", []), where), edits)


def _colour(v, where: str) -> tuple[float, float, float] | None:
    if v is None:
        return None
    if (not isinstance(v, list) or len(v) != 3
            or not all(_is_number(x) and 0.0 <= x <= 1.0 for x in v)):
        raise InputError(f"{where}: 'colour' must be 3 numbers in [0, 1], got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _samples(v, where: str) -> np.ndarray:
    if not isinstance(v, list):
        raise InputError(f"{where}: 'samples' must be a list of sample indices")
    bad = next((s for s in v if not _is_int(s) or s < 0), None)
    if bad is not None:
        raise InputError(f"{where}: 'samples' must hold non-negative integers, got {bad!r}")
    return np.unique(np.asarray(v, dtype=np.int64))


def _check_disjoint(constraints: list[SessionConstraint]) -> None:
    """A sample in two constraints makes every solve fail: refuse it on open."""
    if not constraints:
        return
    samples = np.concatenate([c.samples for c in constraints])
    owners = np.concatenate([np.full(c.samples.size, i) for i, c in enumerate(constraints)])
    order = np.argsort(samples, kind="stable")
    twice = np.flatnonzero(np.diff(samples[order]) == 0)
    if twice.size:
        a, b = order[twice[0]], order[twice[0] + 1]
        label = [f"{i}" + (f" ('{c.name}')" if c.name else "") for i, c in enumerate(constraints)]
        raise InputError(f"sample {int(samples[a])} is in two constraints, "
                         f"{label[owners[a]]} and {label[owners[b]]}")


def build_document(data: SessionData) -> Document:
    """Open the session's dataset and restore its constraints (no solve yet)."""
    doc = open_source(data.dataset, PropagationSettings(graph=data.graph))
    if data.n_samples is not None and data.n_samples != doc.n_samples:
        raise InputError(
            f"the session was made for {data.n_samples} samples, the dataset has {doc.n_samples}"
        )
    doc.restore(data)
    return doc


def load_session(path: str | os.PathLike) -> tuple[Document, dict]:
    """The document a session file describes, and its view state."""
    data = read_session(path)
    try:
        return build_document(data), data.view
    except InputError as err:
        raise err.with_path(path) from None
