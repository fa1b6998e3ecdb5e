"""Which edit operations make sense on which parameter group, for generated panels.

The base operations (scale, offset) apply everywhere. A model's extra
operations (hue, glossiness ...) may only act on some groups, so each one is
tried on the model's default parameters: it is offered on a group when a
non-neutral value there changes something.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.edits import Constraint, EditPlan, operations_of, parse_edit


@dataclass(frozen=True)
class OpSchema:
    op: str
    kind: str  # "factor" (positive, neutral 1, log slider) or "linear" (neutral 0)
    neutral: float
    low: float
    high: float


@dataclass(frozen=True)
class GroupSchema:
    group: str
    columns: tuple[int, ...]
    ops: tuple[OpSchema, ...]

    @property
    def is_rgb(self) -> bool:
        return len(self.columns) == 3


def op_kind(model: BRDFModel, op: str) -> str:
    """Factor operations reject 0 (their value must be positive)."""
    return "factor" if operations_of(model)[op].check(np.zeros(1)) else "linear"


def _changes(model: BRDFModel, group: str, op: str, value: float) -> bool:
    params = model.clamp(model.defaults[None, :] * 0.8 + model.lows[None, :] * 0.2)
    try:
        edits = parse_edit(model, {group: {op: value}})
        out = EditPlan(model, [Constraint("t", [0], edits)]).apply(params, np.ones((1, 1)))
    except ValueError:  # the operation refuses this group
        return False
    return bool(np.any(out != params))


def edit_schema(model: BRDFModel) -> list[GroupSchema]:
    """The groups of ``model`` and the operations each offers (worked out once per model
    class and layout: trying the operations may import their libraries, which the
    worker that reads a file does ahead of the panels)."""
    key = (type(model), model.param_names)
    if key not in _SCHEMAS:
        _SCHEMAS[key] = tuple(_group_schema(model, group, cols)
                              for group, cols in model.groups.items())
    return list(_SCHEMAS[key])


_SCHEMAS: dict[tuple, tuple[GroupSchema, ...]] = {}


def _group_schema(model: BRDFModel, group: str, cols: tuple[int, ...]) -> GroupSchema:
    extra = [op for op in operations_of(model) if op not in ("scale", "offset")]
    span = float(np.max(model.highs[list(cols)] - model.lows[list(cols)]))
    ops = [OpSchema("scale", "factor", 1.0, 1 / 16, 16.0),
           OpSchema("offset", "linear", 0.0, -span, span)]
    for op in extra:
        kind = op_kind(model, op)
        probe = 1.5 if kind == "factor" else 30.0
        if _changes(model, group, op, probe):
            ops.append(OpSchema(op, kind, 1.0 if kind == "factor" else 0.0,
                                *((1 / 16, 16.0) if kind == "factor" else (-180.0, 180.0))))
    return GroupSchema(group, tuple(cols), tuple(ops))
