"""The EDITS.json file of ``appedit-viz propagate``.

``{"alpha": 0.0, "neighbors": 10, "constraints": [{"name": "gold", "samples":
[12, 40], "edit": {"kd": {"scale": [0.5, 0.5, 0.5]}}}]}``. Sample indices run
over all frames. Unknown keys are errors, so that a typo never passes silently.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.edits import Constraint, parse_edit
from appedit_viz.core.errors import InputError

TOP_KEYS = {"alpha", "neighbors", "transfer", "sigma", "solver", "tol", "features", "tolerance",
            "constraints", "version"}
CONSTRAINT_KEYS = {"name", "samples", "edit", "color"}


@dataclass
class EditFile:
    constraints: list[Constraint]
    settings: dict  # alpha / neighbors / transfer / sigma / solver / tol, if given


def load_edit_file(path: str | os.PathLike, model: BRDFModel, n_samples: int) -> EditFile:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such file", path) from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"cannot be read ({err})", path) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(f"malformed JSON: {err.msg} at line {err.lineno} column {err.colno}",
                         path) from None
    try:
        return parse_edit_document(doc, model, n_samples)
    except (InputError, ValueError) as err:
        raise InputError(str(err), path) from None


def parse_edit_document(doc, model: BRDFModel, n_samples: int) -> EditFile:
    if not isinstance(doc, dict):
        raise InputError("the top level must be a JSON object")
    unknown = set(doc) - TOP_KEYS
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(sorted(unknown))} "
                         f"(known: {', '.join(sorted(TOP_KEYS))})")
    raw = doc.get("constraints")
    if not isinstance(raw, list) or not raw:
        raise InputError("no constraints: 'constraints' must be a non-empty list")
    constraints = [_constraint(c, i, model, n_samples) for i, c in enumerate(raw)]
    _check_unique(constraints)
    settings = {k: doc[k] for k in TOP_KEYS - {"constraints", "version"} if k in doc}
    return EditFile(constraints, settings)


def _constraint(raw, i: int, model: BRDFModel, n_samples: int) -> Constraint:
    where = f"constraint {i}"
    if not isinstance(raw, dict):
        raise InputError(f"{where} must be an object")
    unknown = set(raw) - CONSTRAINT_KEYS
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    name = raw.get("name", f"constraint {i + 1}")
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: 'name' must be a non-empty string")
    where = f"constraint '{name}'"
    samples = raw.get("samples")
    if not isinstance(samples, list) or not samples:
        raise InputError(f"{where}: 'samples' must be a non-empty list of sample indices")
    if not all(isinstance(s, int) and not isinstance(s, bool) for s in samples):
        raise InputError(f"{where}: 'samples' must hold integers")
    arr = np.asarray(samples, dtype=np.int64)
    bad = (arr < 0) | (arr >= n_samples)
    if bad.any():
        raise InputError(f"{where}: sample index {int(arr[bad][0])} is out of range "
                         f"[0, {n_samples - 1}]")
    try:
        edits = parse_edit(model, raw.get("edit", {}))
    except ValueError as err:
        raise InputError(f"{where}: {err}") from None
    return Constraint(name=name, samples=arr, edits=edits)


def _check_unique(constraints: list[Constraint]) -> None:
    names = [c.name for c in constraints]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise InputError(f"constraint names must be unique: {', '.join(sorted(dup))}")
    owner: dict[int, str] = {}
    for c in constraints:
        for s in c.samples.tolist():
            if s in owner:
                raise InputError(f"sample {s} is in two constraints, '{owner[s]}' and '{c.name}'")
            owner[s] = c.name


def edit_document(constraints: list[Constraint], settings: dict | None = None) -> dict:
    """The inverse of ``parse_edit_document``, for writing EDITS.json files."""
    doc = dict(settings or {})
    doc["constraints"] = [
        {"name": c.name, "samples": c.samples.tolist(), "edit": c.edit_json()}
        for c in constraints
    ]
    return doc
