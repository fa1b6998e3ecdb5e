"""Sessions: the document as versioned JSON (glue-style), and back.

A session names its dataset (a file path, or ``demo:NAME`` for a built-in
demo), the painted sample indices per constraint, each constraint's name,
colour and edits, the graph settings (neighbours, alpha ...), the light and
whatever view state the GUI adds (camera). Older versions are migrated on
load; newer ones are refused with a one-line error.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from appedit_viz.core.atomic import write_text_atomic
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import GraphSettings
from appedit_viz.core.propagation import PropagationSettings
from appedit_viz.model.document import Document

FORMAT = "appedit-viz-session"
VERSION = 1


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
    g = doc.propagator.settings.graph
    return {
        "format": FORMAT,
        "version": VERSION,
        "dataset": doc.source,
        "n_samples": doc.n_samples,
        "graph": asdict(g),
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
class SessionData:
    """A parsed, checked session, ready to build a document from."""

    dataset: str
    graph: GraphSettings
    light: list[float]
    light_intensity: float
    active: int
    constraints: list[dict]
    view: dict = field(default_factory=dict)
    n_samples: int | None = None


def read_session(path: str | os.PathLike) -> SessionData:
    p = Path(path)
    try:
        raw = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no such session file", p) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"not a readable JSON session ({err})", p) from None
    try:
        return parse_session(raw, base=p.parent)
    except InputError as err:
        raise err.with_path(p) from None


def parse_session(raw: dict, base: Path | None = None) -> SessionData:
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise InputError(f"not an appedit-viz session (missing \"format\": \"{FORMAT}\")")
    version = raw.get("version")
    if not isinstance(version, int) or version < 0:
        raise InputError(f"bad session version {version!r}")
    if version > VERSION:
        raise InputError(f"session version {version} is newer than this program ({VERSION})")
    if version == 0:
        raw = _migrate_v0(raw)
    dataset = raw.get("dataset")
    if not isinstance(dataset, str) or not dataset:
        raise InputError("session names no dataset")
    if base is not None and not dataset.startswith("demo:") and not Path(dataset).is_absolute():
        dataset = os.fspath((base / dataset).resolve())
    try:
        graph = GraphSettings(**raw.get("graph", {}))
    except (TypeError, ValueError) as err:
        raise InputError(f"bad graph settings: {err}") from None
    constraints = raw.get("constraints", [])
    if not isinstance(constraints, list) or not all(isinstance(c, dict) for c in constraints):
        raise InputError("'constraints' must be a list of objects")
    return SessionData(
        dataset=dataset, graph=graph, light=_vector(raw.get("light", [0.3, 0.4, 0.866])),
        light_intensity=float(raw.get("light_intensity", 3.0)),
        active=int(raw.get("active", 0)), constraints=constraints,
        view=raw.get("view", {}) or {}, n_samples=raw.get("n_samples"),
    )


def _migrate_v0(raw: dict) -> dict:
    """Version 0 kept strokes as {"strokes": {name: [indices]}} and edits by name."""
    edits = raw.get("edits", {})
    strokes = raw.get("strokes", {})
    if not isinstance(strokes, dict):
        raise InputError("version 0 'strokes' must map constraint names to sample lists")
    return {**raw, "constraints": [
        {"name": name, "samples": samples, "edits": edits.get(name, {})}
        for name, samples in strokes.items()
    ]}


def _vector(v) -> list[float]:
    try:
        out = [float(x) for x in v]
    except (TypeError, ValueError):
        raise InputError("'light' must be a list of 3 numbers") from None
    if len(out) != 3 or not np.all(np.isfinite(out)) or not np.any(out):
        raise InputError("'light' must be a non-zero list of 3 finite numbers")
    return out


def build_document(data: SessionData) -> Document:
    """Open the session's dataset and restore its constraints (no solve yet)."""
    doc = open_source(data.dataset, PropagationSettings(graph=data.graph))
    if data.n_samples is not None and data.n_samples != doc.n_samples:
        raise InputError(
            f"the session was made for {data.n_samples} samples, the dataset has {doc.n_samples}"
        )
    restore_constraints(doc, data)
    return doc


def restore_constraints(doc: Document, data: SessionData) -> None:
    for i, c in enumerate(data.constraints):
        samples = np.asarray(c.get("samples", []), dtype=np.int64)
        if samples.size and (samples.min() < 0 or samples.max() >= doc.n_samples):
            raise InputError(f"constraint {i} has sample indices outside [0, {doc.n_samples - 1}]")
        try:
            state = doc.add_constraint(c.get("name"), c.get("edits") or {}, c.get("colour"))
        except ValueError as err:
            raise InputError(f"constraint {i}: {err}") from None
        state.mask[samples] = True
    doc.undo = type(doc.undo)(doc.undo.limit)  # a restored session starts a fresh history
    doc.set_light(np.array(data.light))
    doc.light_intensity = data.light_intensity
    doc.set_active(min(max(data.active, 0), len(doc.constraints) - 1))
    doc._masks_changed([c.cid for c in doc.constraints])


def load_session(path: str | os.PathLike) -> tuple[Document, dict]:
    """The document a session file describes, and its view state."""
    data = read_session(path)
    try:
        return build_document(data), data.view
    except InputError as err:
        raise err.with_path(path) from None
