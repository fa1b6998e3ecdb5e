"""Edits (paper Sec. 5.2, influence function decomposition).

A constraint carries operations on parameters or parameter groups. For each
operation the propagated value at sample i is ``e_i = sum_c g_c u_ci``; a
constraint without an operation on a parameter has g = 0 there, which is how
"change this but not that" works. ``scale`` propagates in log space
(``p * s**u``), ``offset`` linearly (``p + u * o``). Results are clamped to
the model's valid range. Changing edit values never re-solves.

Models may add operations (hue, glossiness ...) by returning ``Operation``
objects from ``BRDFModel.edit_operations()``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.kernels import scale_offset_clamp


class Operation:
    """How one kind of edit is encoded into g and applied with e = sum g u."""

    name: str = ""

    def encode(self, model: BRDFModel, columns: tuple[int, ...], value: np.ndarray) -> np.ndarray:
        """User value (already broadcast to len(columns)) -> propagated g."""
        return value

    def apply(
        self, model: BRDFModel, params: np.ndarray, columns: tuple[int, ...], e: np.ndarray
    ) -> None:
        """Change ``params[:, columns]`` in place given e (N, len(columns))."""
        raise NotImplementedError

    def check(self, value: np.ndarray) -> str | None:
        """A problem with the user's value, or None."""
        return None

    def accepts(self, model: BRDFModel, columns: tuple[int, ...]) -> str | None:
        """Why this operation cannot act on these columns of ``model``, or None."""
        return None


class Scale(Operation):
    name = "scale"

    def check(self, value):
        return None if np.all(value > 0) else "scale factors must be positive"

    def encode(self, model, columns, value):
        return np.log(value)

    def apply(self, model, params, columns, e):
        params[:, column_index(columns)] *= np.exp(e)


class Offset(Operation):
    name = "offset"

    def apply(self, model, params, columns, e):
        params[:, column_index(columns)] += e


def column_index(columns: tuple[int, ...]) -> slice | list[int]:
    """A slice for consecutive columns (a view: no gather and scatter), else a list."""
    cols = list(columns)
    if cols and cols == list(range(cols[0], cols[-1] + 1)):
        return slice(cols[0], cols[-1] + 1)
    return cols


BASE_OPERATIONS: dict[str, Operation] = {"scale": Scale(), "offset": Offset()}


def operations_of(model: BRDFModel) -> dict[str, Operation]:
    """The base operations plus any the model adds, in application order."""
    ops = dict(BASE_OPERATIONS)
    ops.update({op.name: op for op in model.edit_operations()})
    return ops


@dataclass
class ParamEdit:
    """One operation of one constraint on one parameter or group."""

    key: str
    op: str
    value: np.ndarray  # one value per addressed column

    def to_json(self):
        v = self.value.tolist()
        return v[0] if len(v) == 1 else v


@dataclass
class Constraint:
    """A named set of painted samples and the edit they ask for."""

    name: str
    samples: np.ndarray
    edits: list[ParamEdit] = field(default_factory=list)

    def __post_init__(self):
        samples = np.array(self.samples, dtype=np.int64)  # a copy: the caller's may change
        # painted masks give sorted, distinct indices (flatnonzero): a check of O(n), where
        # unique would sort millions of them at every solve request
        ordered = samples.ndim == 1 and bool(np.all(samples[1:] > samples[:-1]))
        self.samples = samples if ordered else np.unique(samples)

    def edit_json(self) -> dict:
        out: dict[str, dict] = {}
        for e in self.edits:
            out.setdefault(e.key, {})[e.op] = e.to_json()
        return out


def parse_edit(model: BRDFModel, spec: Mapping) -> list[ParamEdit]:
    """``{"kd": {"scale": [0.5, 0.5, 0.5]}, "alpha": {"scale": 2}}`` -> ParamEdits.

    Raises ValueError with a one-line message on unknown keys, operations or
    malformed values.
    """
    if not isinstance(spec, Mapping):
        raise ValueError("'edit' must be an object of {parameter or group: {operation: value}}")
    ops = operations_of(model)
    edits: list[ParamEdit] = []
    touched: set[tuple[str, int]] = set()
    for key, operations in spec.items():
        try:
            columns = model.columns(key)
        except KeyError:
            raise ValueError(
                f"unknown edit key '{key}' for model '{model.name}' "
                f"(parameters: {', '.join(model.param_names)}; groups: {', '.join(model.groups)})"
            ) from None
        if not isinstance(operations, Mapping) or not operations:
            raise ValueError(f"edit of '{key}' must be an object of {{operation: value}}")
        for op_name, raw in operations.items():
            if op_name not in ops:
                raise ValueError(
                    f"unknown operation '{op_name}' on '{key}' (known: {', '.join(ops)})"
                )
            value = _broadcast(raw, len(columns), f"{op_name} of '{key}'")
            problem = ops[op_name].check(value) or ops[op_name].accepts(model, columns)
            if problem:
                raise ValueError(f"{op_name} of '{key}': {problem}")
            for col in columns:
                if (op_name, col) in touched:
                    name = model.param_names[col]
                    raise ValueError(f"parameter '{name}' gets '{op_name}' twice")
                touched.add((op_name, col))
            edits.append(ParamEdit(key, op_name, value))
    return edits


def _broadcast(raw, n: int, what: str) -> np.ndarray:
    try:
        value = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number or a list of numbers") from None
    if value.ndim == 0:
        value = np.full(n, float(value))
    if value.shape != (n,):
        raise ValueError(f"{what} needs 1 or {n} values, got {value.size}")
    if not np.isfinite(value).all():
        raise ValueError(f"{what} must be finite")
    return value


EDIT_BLOCK_ROWS = 1 << 18  # samples edited at a time by the core operations


class EditPlan:
    """The g matrices of every operation, so re-applying edits is two matmuls."""

    def __init__(self, model: BRDFModel, constraints: Sequence[Constraint]):
        self.model = model
        self.ops = operations_of(model)
        n_c, n_p = len(constraints), model.n_params
        self.g: dict[str, np.ndarray] = {}
        self.used: dict[str, np.ndarray] = {}
        for c, con in enumerate(constraints):
            for e in con.edits:
                cols = model.columns(e.key)
                op = self.ops[e.op]
                problem = op.accepts(model, cols)  # once per plan, never per apply
                if problem:
                    raise ValueError(f"{e.op} of '{e.key}': {problem}")
                g = self.g.setdefault(e.op, np.zeros((n_c, n_p)))
                self.used.setdefault(e.op, np.zeros(n_p, dtype=bool))[list(cols)] = True
                g[c, list(cols)] = op.encode(model, cols, e.value)

    @property
    def touched(self) -> np.ndarray:
        """(P,) bool: the columns some operation of the plan writes."""
        mask = np.zeros(self.model.n_params, dtype=bool)
        for used in self.used.values():
            mask |= used
        return mask

    def apply(self, params: np.ndarray, influence: np.ndarray,
              out: np.ndarray | None = None, original: np.ndarray | None = None) -> np.ndarray:
        """Edited parameters (N, P) given influences (C, N).

        Work is proportional to the edited columns only: untouched columns are
        never recomputed or re-clamped. ``out=None`` returns an edited copy.
        Otherwise the touched columns of ``out`` are reset from ``params`` and
        edited there, the others left alone (they must already equal
        ``params``, which ``EditBuffer`` guarantees); ``out`` may be ``params``
        itself, to edit in place without a second (N, P) array. ``original``
        is ``params[:, touched]`` as a contiguous block, if the caller has it.
        """
        params = np.asarray(params, dtype=np.float64)
        u = np.asarray(influence, dtype=np.float64)
        if out is None:
            out = params.copy()
        elif out.shape != params.shape or out.dtype != np.float64:
            raise ValueError(f"out must be float64 {params.shape}, got {out.dtype} {out.shape}")
        cols = np.flatnonzero(self.touched)
        if not cols.size:
            return out
        index = column_index(tuple(cols.tolist()))
        if set(self.g) <= set(BASE_OPERATIONS):
            self._scale_and_offset(params, original, u, cols, out, index)
            return out
        old = params[:, index].copy() if original is None else original
        out[:, index] = old
        for name, op in self.ops.items():
            if name not in self.g:
                continue
            op_cols = tuple(int(i) for i in np.flatnonzero(self.used[name]))
            e = u.T @ self.g[name][:, op_cols]
            op.apply(self.model, out, op_cols, e)
        return self._clamp_changed(out, index, old, cols)

    def _scale_and_offset(self, params: np.ndarray, original: np.ndarray | None,
                          u: np.ndarray, cols: np.ndarray, out: np.ndarray, index) -> None:
        """The core operations on the touched columns, into ``out``, a block of rows
        at a time.

        The same arithmetic in the same order as ``Scale``/``Offset.apply``: numpy
        forms the factors ``exp(u^T g)`` and offsets ``u^T g`` of a block, then one
        compiled pass computes ``v * f + o``, clamps what changed and writes
        ``out``'s columns. Blocks bound the temporaries (their page faults would
        dominate the cost) and each block's old values are read before its rows
        of ``out`` (which may be ``params``) are written.
        """
        position = np.full(self.model.n_params, -1)
        position[cols] = np.arange(len(cols))
        plan = []
        for name in BASE_OPERATIONS:
            of = np.full(len(cols), -1, dtype=np.int64)
            g = None
            if name in self.g:
                op_cols = np.flatnonzero(self.used[name])
                g = self.g[name][:, op_cols]
                of[position[op_cols]] = np.arange(len(op_cols))
            plan.append((name, g, of))
        lows = np.ascontiguousarray(self.model.lows[cols], dtype=np.float64)
        highs = np.ascontiguousarray(self.model.highs[cols], dtype=np.float64)
        direct = out.flags.c_contiguous
        at = cols.astype(np.int64) if direct else np.arange(len(cols), dtype=np.int64)
        for lo in range(0, len(params), EDIT_BLOCK_ROWS):
            hi = min(lo + EDIT_BLOCK_ROWS, len(params))
            old = np.ascontiguousarray(params[lo:hi, index] if original is None
                                       else original[lo:hi])
            terms = []
            for name, g, of in plan:
                values = np.empty((hi - lo, 0))
                if g is not None:
                    e = u[:, lo:hi].T @ g
                    values = np.ascontiguousarray(np.exp(e) if name == "scale" else e)
                terms += [values, of]
            target = out[lo:hi] if direct else np.empty(old.shape)
            scale_offset_clamp(old, *terms, lows, highs, at, target)
            if not direct:
                out[lo:hi, index] = target

    def _clamp_changed(self, out, index, old, cols) -> np.ndarray:
        """Clamp only what changed, so unedited samples stay bit-exact."""
        new = out[:, index]
        lows, highs = self.model.lows[cols], self.model.highs[cols]
        out[:, index] = np.where(new != old, np.clip(new, lows, highs), old)
        return out


class EditBuffer:
    """Edited parameters kept from one edit change to the next.

    A fresh (N, P) result per change costs a full copy and, worse, the page
    faults of a new allocation, for an edit that may touch a few of many
    columns. This keeps one
    array and rewrites only the columns the current or previous plan
    touches. The array returned is read-only and changes on the next call.
    """

    def __init__(self, params: np.ndarray):
        self.source = params  # what the buffer was made for (identity, for callers)
        self.params = np.asarray(params, dtype=np.float64)
        self._out: np.ndarray | None = None
        self._dirty = np.zeros(self.params.shape[1], dtype=bool)  # may differ from params
        self._ever = np.zeros(self.params.shape[1], dtype=bool)  # have differed, some call
        self._block: tuple[tuple[int, ...], np.ndarray] | None = None
        self._last_plan: EditPlan | None = None  # the plan the kept result was made with

    def apply(self, plan: EditPlan, influence: np.ndarray,
              rows: np.ndarray | None = None) -> np.ndarray:
        """``plan`` applied with ``influence`` (C, N); only ``rows`` if given (others
        must have zero influence, so they keep their parameters)."""
        if self._out is None:
            self._out = self.params.copy()
        out = self._out
        out.flags.writeable = True
        touched = plan.touched
        stale = np.flatnonzero(self._dirty & ~touched)
        if stale.size:
            index = column_index(tuple(stale.tolist()))
            out[:, index] = self.params[:, index]
        if rows is None or len(rows) == len(out):
            plan.apply(self.params, influence, out=out, original=self._original(touched))
        else:
            cols = np.flatnonzero(touched)
            if cols.size:
                index = column_index(tuple(cols.tolist()))
                out[:, index] = self.params[:, index]
                out[rows] = plan.apply(self.params[rows], np.asarray(influence)[:, rows])
        self._dirty = touched
        self._ever |= touched
        self._last_plan = plan
        out.flags.writeable = False
        return out

    def update_rows(self, plan: EditPlan, influence: np.ndarray,
                    rows: np.ndarray) -> np.ndarray:
        """The last result with only ``rows`` re-applied under new ``influence`` (C, N):
        the same as ``apply(plan, influence)`` when outside ``rows`` the influence
        equals the last call's and ``plan`` is the last call's plan (else a full
        ``apply``). A preview of a solve changes some rows, so it pays for those."""
        if self._out is None or self._last_plan is not plan:
            return self.apply(plan, influence)
        rows = np.asarray(rows, dtype=np.int64)
        out = self._out
        if rows.size and plan.touched.any():
            out.flags.writeable = True
            out[rows] = plan.apply(self.params[rows], np.asarray(influence)[:, rows])
            out.flags.writeable = False
        return out

    @property
    def edited_columns(self) -> np.ndarray:
        """Columns any result of this buffer has rewritten: outside them every result
        equals ``params``, so two results can differ only there (a view that
        re-shades an edit change compares just these)."""
        return np.flatnonzero(self._ever)

    def _original(self, touched: np.ndarray) -> np.ndarray | None:
        """``params[:, touched]`` as a block, kept while the same columns are edited
        (dragging one slider): the source never changes, so gathering it once is enough."""
        key = tuple(np.flatnonzero(touched).tolist())
        if not key:
            return None
        if self._block is None or self._block[0] != key:
            self._block = (key, self.params[:, column_index(key)].copy())
        return self._block[1]
