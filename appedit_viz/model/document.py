"""The document: one open material, its constraints and edits, and what to show.

This is the application's single source of truth and the only writer of its
state. Views read it and listen to its signals; every user change goes
through a command (``execute``) so it can be undone, and commands change the
document only through its ``write_*`` / ``insert_constraint`` /
``take_constraint`` methods, each of which announces what it changed. Long
computations (features, graph, solves) run elsewhere and hand their results
back with ``set_influence``. No Qt here.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.edits import Constraint, EditBuffer, EditPlan, parse_edit
from appedit_viz.core.errors import InputError
from appedit_viz.core.graph import AppearanceGraph, GraphSettings
from appedit_viz.core.propagation import PropagationSettings, Propagator
from appedit_viz.core.reduction import Reduction
from appedit_viz.model.commands import (
    AddConstraint,
    Command,
    MaskChange,
    RemoveConstraint,
    SetConstraintAttr,
    SetEdit,
    SetSettings,
    UndoStack,
)
from appedit_viz.model.events import Signal
from appedit_viz.model.influences import NodeHistory, StoredInfluences, node_rows
from appedit_viz.model.selection import Selection

if TYPE_CHECKING:
    from appedit_viz.model.session import SessionData

PALETTE = (
    (0.89, 0.10, 0.11), (0.22, 0.49, 0.72), (0.30, 0.69, 0.29), (0.60, 0.31, 0.64),
    (1.00, 0.50, 0.00), (1.00, 1.00, 0.20), (0.65, 0.34, 0.16), (0.97, 0.51, 0.75),
)
EditSpec = dict[str, dict[str, float | list[float]]]


@dataclass(eq=False)
class ConstraintState:
    """A named, coloured set of painted samples and the edit it asks for.

    ``cid`` is stable across renames and is the name the core sees, so warm
    starts and influence rows follow the constraint, not its label.
    """

    cid: int
    name: str
    colour: tuple[float, float, float]
    mask: np.ndarray
    edits: EditSpec = field(default_factory=dict)

    @property
    def samples(self) -> np.ndarray:
        return np.flatnonzero(self.mask)

    @property
    def count(self) -> int:
        return int(np.count_nonzero(self.mask))

    def to_core(self, model: BRDFModel) -> Constraint:
        return Constraint(str(self.cid), self.samples, parse_edit(model, self.edits))


@dataclass(frozen=True)
class SettingsChange:
    """What a settings change switched: the graph, the solver, or both."""

    graph: bool
    solver: bool


@dataclass(frozen=True)
class ParamsChange:
    """Where ``displayed_params()`` may differ from before the change.

    ``rows`` are sample indices and ``columns`` parameter columns; outside
    both the displayed parameters are unchanged, so a view that re-shades
    compares only there.
    """

    rows: np.ndarray
    columns: np.ndarray


@dataclass
class SolveRequest:
    """A snapshot of what a solve needs, taken on the main thread."""

    revision: int
    cids: list[int]
    constraints: list[Constraint]


class Document:
    """Dataset + model + propagator + constraints + display state, evented."""

    def __init__(
        self, dataset: MaterialDataset, model: BRDFModel, source: str | None = None,
        settings: PropagationSettings | None = None, undo_limit: int = 200,
    ) -> None:
        self._dataset = dataset
        self.model = model
        self.source = source
        self.propagator = Propagator(dataset, model, settings)
        self.constraints: list[ConstraintState] = []
        self.active = -1
        self.light = np.array([0.3, 0.4, 0.866])
        self.light /= np.linalg.norm(self.light)
        self.light_intensity = 3.0
        self.show_original = False
        self.frame = 0
        self.undo = UndoStack(undo_limit)
        self._influence = StoredInfluences()
        self._final = self._influence  # the last finished solve (previews excluded)
        self.node_history = NodeHistory()  # nodes the last node-row changes touched
        self._next_cid = 0
        self._edited: np.ndarray | None = None
        self._buffer: EditBuffer | None = None
        self._plan: EditPlan | None = None
        self._rows: np.ndarray | None = None
        self._matrix: np.ndarray | None = None
        self.mask_revision = 0
        self.influence_token = 0  # moves on with every change of the stored influences
        self._stroke: list[tuple[int, np.ndarray, bool]] | None = None
        self._stroke_erase = False
        self.events = _DocumentEvents()
        self.selection = Selection(dataset.n_samples)  # shared by every linked view

    # -- queries ----------------------------------------------------------------
    @property
    def dataset(self) -> MaterialDataset:
        """Fixed for the document's life: caches and views key on its samples."""
        return self._dataset

    @property
    def n_samples(self) -> int:
        return self.dataset.n_samples

    @property
    def graph_settings(self) -> GraphSettings:
        return self.propagator.settings.graph

    @property
    def solver(self) -> str:
        return self.propagator.settings.solver

    def index_of(self, cid: int) -> int:
        for i, c in enumerate(self.constraints):
            if c.cid == cid:
                return i
        raise KeyError(cid)

    def constraint(self, cid: int) -> ConstraintState:
        return self.constraints[self.index_of(cid)]

    @property
    def active_constraint(self) -> ConstraintState | None:
        return self.constraints[self.active] if 0 <= self.active < len(self.constraints) else None

    def labels(self) -> np.ndarray:
        """Index of the constraint each sample is painted into, or -1."""
        out = np.full(self.n_samples, -1, dtype=np.int64)
        for i, c in enumerate(self.constraints):
            out[c.mask] = i
        return out

    def influence_matrix(self) -> np.ndarray | None:
        """(C, N) influences aligned to the current constraints (0 where unsolved).

        Cached (read-only) until the influences or the constraints change, since
        every view and every edit re-application reads it.
        """
        if not self._influence or not self.constraints:
            return None
        if self._matrix is None:
            out = np.zeros((len(self.constraints), self.n_samples))
            for i, c in enumerate(self.constraints):
                row = self._influence.sample_row(c.cid)
                if row is not None:
                    out[i] = row
            out.setflags(write=False)
            self._matrix = out
        return self._matrix

    def influence_of(self, cid: int) -> np.ndarray | None:
        """(N,) influences of constraint ``cid`` on every sample (read-only), or None."""
        return self._influence.sample_row(cid)

    @property
    def influence_reduction(self) -> Reduction | None:
        """The reduction whose nodes the stored influences are kept on (one value per
        node, see ``node_influence``), or None when they are kept per sample."""
        return self._influence.reduction

    def node_influence(self, cid: int) -> np.ndarray | None:
        """(M,) influences of ``cid`` on the nodes of ``influence_reduction``, or None."""
        return self._influence.node_row(cid)

    def edited_params(self) -> np.ndarray:
        """Parameters with every edit applied (cached until edits or influences change).

        Read-only, and rewritten in place by the next edit change (one buffer,
        only the edited columns rewritten: see ``EditBuffer``); copy to keep.
        Only samples with some non-zero influence can change (e = 0 leaves a
        sample bit-exact), so only those rows go through the edit plan.
        """
        if self._edited is None:
            inf = self.influence_matrix()
            rows = self.edit_rows()
            out = self.dataset.params
            if inf is not None and rows.size:
                if self._buffer is None:
                    self._buffer = EditBuffer(self.dataset.params)
                out = self._buffer.apply(self._edit_plan(), inf, rows)
            self._edited = out
        return self._edited

    def edit_rows(self) -> np.ndarray:
        """Samples with a non-zero influence of some constraint: the only ones edits touch."""
        if self._rows is None:
            inf = self.influence_matrix()
            self._rows = (np.empty(0, dtype=np.int64) if inf is None
                          else np.flatnonzero((inf != 0).any(axis=0)))
        return self._rows

    def displayed_params(self) -> np.ndarray:
        return self.dataset.params if self.show_original else self.edited_params()

    def edited_columns(self) -> np.ndarray:
        """Parameter columns in which some ``edited_params()`` result of this document
        has differed from ``dataset.params``; outside them every result equals it."""
        if self._buffer is None:
            return np.empty(0, dtype=np.int64)
        return self._buffer.edited_columns

    def edited_dataset(self) -> MaterialDataset:
        """A snapshot: its parameters are a copy, untouched by later edits."""
        return self.dataset.with_params(self.edited_params().copy())

    def graph(self) -> AppearanceGraph:
        """The graph indexed by samples (a view of the node graph when reduced)."""
        return self.propagator.sample_graph()

    # -- commands -----------------------------------------------------------------
    def execute(self, command: Command) -> None:
        command.redo(self)
        self.undo.push(command)

    def do_undo(self) -> bool:
        return self.undo.undo(self)

    def do_redo(self) -> bool:
        return self.undo.redo(self)

    def add_constraint(self, name: str | None = None, edits: EditSpec | None = None,
                       colour: tuple[float, float, float] | None = None) -> ConstraintState:
        state = self._new_constraint(name, edits, colour)
        self.execute(AddConstraint(state, len(self.constraints)))
        return state

    def remove_constraint(self, cid: int) -> None:
        self.execute(RemoveConstraint(self.constraint(cid), self.index_of(cid)))

    def rename_constraint(self, cid: int, name: str) -> None:
        old = self.constraint(cid).name
        if name and name != old:
            self.execute(SetConstraintAttr(cid, "name", old, name))

    def recolour_constraint(self, cid: int, colour: tuple[float, float, float]) -> None:
        old = self.constraint(cid).colour
        colour = tuple(float(v) for v in colour)
        if colour != old:
            self.execute(SetConstraintAttr(cid, "colour", old, colour))

    def set_edit(self, cid: int, key: str, op: str, value: list[float] | float | None,
                 merge: bool = False) -> None:
        """Set (or with None remove) one operation; ``merge`` folds slider drags into one step."""
        c = self.constraint(cid)
        old = c.edits.get(key, {}).get(op)
        new = None if value is None else [float(v) for v in np.atleast_1d(value)]
        if new is not None and len(new) == 1:
            new = new[0]  # one value for the whole group, as in edit files
        if new == old:
            return
        trial = {k: dict(v) for k, v in c.edits.items()}
        if new is None:
            trial.get(key, {}).pop(op, None)
        else:
            trial.setdefault(key, {})[op] = new
        parse_edit(self.model, {k: v for k, v in trial.items() if v})
        self.execute(SetEdit(cid, key, op, old, new, merge))

    def set_settings(self, graph: GraphSettings | None = None,
                     solver: str | None = None) -> bool:
        """Switch the graph and/or the solver as one undo step; False if nothing changes."""
        old = (self.graph_settings, self.solver)
        new = (old[0] if graph is None else graph, old[1] if solver is None else solver)
        if new == old:
            return False
        self.execute(SetSettings(old, new))
        return True

    def set_active(self, index: int) -> None:
        index = int(index) if self.constraints else -1
        if index != self.active:
            self.active = index
            self.events.active.emit(index)

    # -- strokes: press opens, release closes one undo step ---------------------------
    def begin_stroke(self, erase: bool = False) -> None:
        self._stroke = []
        self._stroke_erase = erase
        self.events.stroke.emit("begin")

    @property
    def stroke_active(self) -> bool:
        return self._stroke is not None

    def stroke_paint(self, indices: np.ndarray) -> int:
        """Add (or erase) samples to the active constraint; returns how many changed."""
        target = self.active_constraint
        if self._stroke is None or target is None:
            return 0
        idx = np.unique(np.asarray(indices, dtype=np.int64))
        changes: list[tuple[int, np.ndarray, bool]] = []
        if self._stroke_erase:
            changes.append((target.cid, idx[target.mask[idx]], False))
        else:
            for c in self.constraints:
                if c is not target:
                    changes.append((c.cid, idx[c.mask[idx]], False))
            changes.append((target.cid, idx[~target.mask[idx]], True))
        changes = [ch for ch in changes if ch[1].size]
        if not changes:
            return 0
        MaskChange(changes).redo(self)
        self._stroke.extend(changes)
        return int(sum(ch[1].size for ch in changes))

    def end_stroke(self) -> bool:
        """Close the stroke; True if it made an undo step (a no-op click does not)."""
        changes, self._stroke = self._stroke, None
        if changes:
            self.undo.push(MaskChange(changes, erase=self._stroke_erase))
        self.events.stroke.emit("end" if changes else "noop")
        return bool(changes)

    def cancel_stroke(self) -> None:
        changes, self._stroke = self._stroke, None
        if changes:
            MaskChange(changes).undo(self)
        self.events.stroke.emit("cancel")

    # -- sessions -----------------------------------------------------------------------
    def restore(self, session: SessionData) -> None:
        """Take a session's constraints, graph, light and active constraint.

        The constraints replace any there are, and the history starts empty
        (undo never goes back past an opened session). Raises InputError
        naming the constraint when a sample index or an edit does not fit.
        """
        for i, c in enumerate(session.constraints):
            if c.samples.size and c.samples[-1] >= self.n_samples:
                raise InputError(f"constraint {i}: sample index {int(c.samples[-1])} is "
                                 f"outside [0, {self.n_samples - 1}]")
        self._next_cid = 0
        states = []
        for i, c in enumerate(session.constraints):
            try:
                state = self._new_constraint(c.name, c.edits, c.colour)
            except ValueError as err:
                raise InputError(f"constraint {i}: 'edits': {err}") from None
            state.mask[c.samples] = True
            states.append(state)
        self.write_settings(session.graph, self.solver)
        self.influence_token += 1
        with self._announcing_params():
            self.constraints = states
            self._influence = self._final = StoredInfluences()
            self.node_history.reset(self.influence_token)
            self.active = max(session.active, 0) if states else -1
            self._constraints_changed()
        self.undo.clear()
        self.light_intensity = session.light_intensity
        self.events.constraints.emit()
        self.events.active.emit(self.active)
        self.set_light(np.array(session.light))
        self.events.samples.emit([c.cid for c in self.constraints])

    # -- results from workers ------------------------------------------------------------
    def solve_request(self) -> SolveRequest | None:
        """What to solve now, or None when nothing is painted."""
        painted = [c for c in self.constraints if c.count]
        if not painted:
            return None
        return SolveRequest(self.mask_revision, [c.cid for c in painted],
                            [c.to_core(self.model) for c in painted])

    def set_influence(self, cids: list[int], values: np.ndarray, revision: int | None = None,
                      final: bool = True, rows: np.ndarray | None = None,
                      base: int | None = None, reduction: Reduction | None = None) -> bool:
        """Store influences (C, N) for ``cids``; stale results (older revision) are dropped.

        ``reduction``: the values are (C, M), one per node of that reduction
        (what a reduced solve gives), kept so; per-sample rows are scattered
        only when read. ``rows`` with ``base``: the values equal the influences
        stored when ``influence_token`` was ``base`` except in ``rows`` (samples,
        or nodes with ``reduction``: a preview that changed part of the
        surface). If nothing else changed since, only those are re-edited and
        announced; otherwise it is a full update.
        """
        if revision is not None and revision != self.mask_revision:
            return False
        if (rows is not None and base is not None and base == self.influence_token
                and not final and all(cid in self._influence for cid in cids)
                and reduction is self._influence.reduction):
            rows = np.asarray(rows, dtype=np.int64)
            if reduction is None:
                self._set_influence_rows(cids, values, rows)
            else:
                self._set_node_rows(cids, values, rows)
            return True
        self.influence_token += 1
        old = self._influence
        with self._announcing_params():
            if reduction is not None:
                kept = (self._influence.nodes if not final
                        and self._influence.reduction is reduction else {})
                self._influence = StoredInfluences(None, reduction, kept).with_node_rows(
                    cids, node_rows(values))
            else:
                kept = {} if final else {c: self._influence.sample_row(c)
                                         for c in self._influence}
                for cid, row in zip(cids, values, strict=True):
                    kept[cid] = np.asarray(row, dtype=np.float64)
                self._influence = StoredInfluences(kept)
            if final:
                self._final = self._influence
            self._edited = self._rows = self._matrix = None
        nodes = changed_nodes(old, self._influence)
        if nodes is None:
            self.node_history.reset(self.influence_token)
        else:  # a solve's result after its previews: views re-draw the nodes that differ
            self.node_history.add(self.influence_token, reduction, nodes)
        self.events.influence.emit(final)
        return True

    def _set_influence_rows(self, cids: list[int], values: np.ndarray, rows: np.ndarray) -> None:
        """``set_influence`` where only ``rows`` changed: those re-edited and announced."""
        self.influence_token += 1
        self.node_history.reset(self.influence_token)
        samples = {c: self._influence.sample_row(c) for c in self._influence}
        for cid, row in zip(cids, values, strict=True):
            samples[cid] = np.asarray(row, dtype=np.float64)
        self._influence = StoredInfluences(samples)
        self._rows_changed(rows)

    def _set_node_rows(self, cids: list[int], values: np.ndarray, nodes: np.ndarray) -> None:
        """``set_influence`` of node rows where only ``nodes`` changed: a new snapshot of
        the rows, the nodes kept for views that catch up (``node_history``); samples are
        re-edited and announced only if someone holds or listens to per-sample results."""
        self.influence_token += 1
        self._influence = self._influence.with_node_rows(cids, node_rows(values))
        red = self._influence.reduction
        self.node_history.add(self.influence_token, red, nodes)
        if self._edited_held() or (self.events.params and not self.show_original):
            changed = np.zeros(red.n_nodes, dtype=bool)
            changed[nodes] = True
            self._rows_changed(np.flatnonzero(changed[red.node_of]))
            return
        self._matrix = self._rows = self._edited = None
        self.events.influence.emit(False)

    def _edited_held(self) -> bool:
        """Whether ``edited_params()`` is held in the edit buffer (rows can be updated)."""
        return (self._edited is not None and self._buffer is not None
                and self._edited is not self.dataset.params)

    def _rows_changed(self, rows: np.ndarray) -> None:
        """Influences changed in the sample ``rows`` only: re-edit those, announce."""
        self._matrix = self._rows = None
        if self._edited_held():
            self._edited = self._buffer.update_rows(self._edit_plan(), self.influence_matrix(),
                                                    rows)
        else:
            self._edited = None
        if self.events.params and not self.show_original:
            self.events.params.emit(ParamsChange(rows, np.flatnonzero(self._edit_plan().touched)))
        self.events.influence.emit(False)

    def revert_preview(self) -> None:
        """Drop partial (preview) influences: back to the last finished solve."""
        if not self._influence.same_rows(self._final):
            self.influence_token += 1
            self.node_history.reset(self.influence_token)
            with self._announcing_params():
                self._influence = self._final
                self._edited = self._rows = self._matrix = None
            self.events.influence.emit(True)

    def clear_influence(self) -> None:
        self.influence_token += 1
        self.node_history.reset(self.influence_token)
        with self._announcing_params():
            self._influence = self._final = StoredInfluences()
            self._edited = self._rows = self._matrix = None
        self.events.influence.emit(True)

    # -- display state -----------------------------------------------------------------
    def set_light(self, direction: np.ndarray) -> None:
        d = np.asarray(direction, dtype=np.float64)
        n = np.linalg.norm(d)
        if n == 0 or not np.isfinite(n):
            raise ValueError("light direction must be a non-zero finite vector")
        self.light = d / n
        self.events.light.emit()

    def set_frame(self, frame: int) -> None:
        """Show another frame of time-varying data (views follow the display event)."""
        frame = int(frame)
        if not 0 <= frame < self.dataset.n_frames:
            raise ValueError(f"frame {frame} outside [0, {self.dataset.n_frames - 1}]")
        if frame != self.frame:
            self.frame = frame
            self.events.display.emit()

    def set_show_original(self, flag: bool) -> None:
        if bool(flag) != self.show_original:
            with self._announcing_params():
                self.show_original = bool(flag)
            self.events.display.emit()

    # -- the writers commands call (each announces what it changed) ----------------------
    def write_masks(self, changes: list[tuple[int, np.ndarray, bool]]) -> None:
        """Set ``mask[indices] = value`` of constraint ``cid``, for each change in order."""
        for cid, idx, value in changes:
            self.constraint(cid).mask[idx] = value
        self.mask_revision += 1
        self.events.samples.emit(sorted({cid for cid, _, _ in changes}))

    def write_edit(self, cid: int, key: str, op: str, value) -> None:
        """One operation's value on one constraint; None removes the operation."""
        edits = self.constraint(cid).edits
        with self._announcing_params():
            if value is None:
                edits.get(key, {}).pop(op, None)
                if key in edits and not edits[key]:
                    del edits[key]
            else:
                edits.setdefault(key, {})[op] = value
            self._edited = self._plan = None
        self.events.edits.emit(cid)

    def insert_constraint(self, state: ConstraintState, index: int) -> None:
        """Put ``state`` (with its mask and edits) at ``index`` and make it active."""
        with self._announcing_params():
            self.constraints.insert(index, state)
            self.active = index
            self._constraints_changed()
        self.events.constraints.emit()
        self.events.active.emit(self.active)

    def take_constraint(self, state: ConstraintState) -> None:
        """Remove ``state``; the object is kept by the caller (undo puts it back)."""
        with self._announcing_params():
            self.constraints.remove(state)
            self.active = min(self.active, len(self.constraints) - 1)
            self._constraints_changed()
        self.events.constraints.emit()
        self.events.active.emit(self.active)

    def write_constraint_attr(self, cid: int, attr: str, value) -> None:
        """Rename or recolour: no effect on the solution, so no re-solve."""
        if attr not in ("name", "colour"):
            raise ValueError(f"constraint attribute '{attr}' is not 'name' or 'colour'")
        setattr(self.constraint(cid), attr, value)
        self.events.constraints.emit()

    def write_settings(self, graph: GraphSettings, solver: str) -> None:
        """Switch the propagator's graph and solver settings.

        ``settings_changing`` comes first so that whoever runs jobs on the
        propagator stops them before the settings they read change; then the
        revision moves on (a result of the old settings is stale) and
        ``settings`` says what changed.
        """
        change = SettingsChange(graph=graph != self.graph_settings, solver=solver != self.solver)
        if not (change.graph or change.solver):
            return
        self.events.settings_changing.emit(change)
        self.propagator.settings = replace(self.propagator.settings, graph=graph, solver=solver)
        self.mask_revision += 1
        self.events.settings.emit(change)

    # -- internals ------------------------------------------------------------------------
    def _new_constraint(self, name: str | None, edits: EditSpec | None,
                        colour: tuple[float, float, float] | None) -> ConstraintState:
        cid = self._next_cid
        state = ConstraintState(
            cid, name or f"edit {cid + 1}",
            tuple(colour) if colour else PALETTE[cid % len(PALETTE)],
            np.zeros(self.n_samples, dtype=bool), dict(edits or {}),
        )
        if edits:
            parse_edit(self.model, state.edits)  # raises ValueError on a bad spec
        self._next_cid += 1
        return state

    def _constraints_changed(self) -> None:
        self._edited = self._rows = self._matrix = self._plan = None
        self.mask_revision += 1
        if self.active >= len(self.constraints):
            self.active = len(self.constraints) - 1

    def _edit_plan(self) -> EditPlan:
        if self._plan is None:
            self._plan = EditPlan(self.model, [c.to_core(self.model) for c in self.constraints])
        return self._plan

    def _footprint(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, columns) outside which ``displayed_params()`` equals ``dataset.params``."""
        if self.show_original or self.influence_matrix() is None:
            empty = np.empty(0, dtype=np.int64)
            return empty, empty
        return self.edit_rows(), np.flatnonzero(self._edit_plan().touched)

    @contextlib.contextmanager
    def _announcing_params(self) -> Iterator[None]:
        """Emit ``params`` with where the displayed parameters may have changed.

        The footprints before and after are only computed while someone
        listens; the event comes before the change's own event, so a view that
        redraws on the latter has already collected the rows and columns.
        """
        if not self.events.params:
            yield
            return
        rows0, cols0 = self._footprint()
        yield
        rows1, cols1 = self._footprint()
        self.events.params.emit(ParamsChange(union_indices(rows0, rows1, self.n_samples),
                                             np.union1d(cols0, cols1)))


def changed_nodes(old: StoredInfluences, new: StoredInfluences) -> np.ndarray | None:
    """Nodes where two snapshots' node rows differ (a row only one holds counts as 0
    in the other), or None unless both are kept on the nodes of one reduction."""
    red = new.reduction
    # an old snapshot without rows is 0 on every node of any reduction, so it compares
    if red is None or (old.reduction is not red and len(old)):
        return None
    differs = np.zeros(red.n_nodes, dtype=bool)
    for cid in {*old, *new}:
        a, b = old.node_row(cid), new.node_row(cid)
        if a is not b:
            differs |= (0.0 if a is None else a) != (0.0 if b is None else b)
    return np.flatnonzero(differs)


def union_indices(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Sorted union of two index sets over range(n), through a mask (no sort of n items)."""
    if a is b or b.size == 0:
        return a
    if a.size == 0:
        return b
    mask = np.zeros(n, dtype=bool)
    mask[a] = True
    mask[b] = True
    return np.flatnonzero(mask)


class _DocumentEvents:
    """One signal per kind of change; views connect to the ones they draw."""

    def __init__(self) -> None:
        self.constraints = Signal("constraints")  # added, removed, renamed, recoloured
        self.samples = Signal("samples")  # painted masks changed (cids)
        self.edits = Signal("edits")  # an edit value changed (cid)
        self.influence = Signal("influence")  # new influences (final: bool)
        self.drawn = Signal("drawn")  # a view drew the influences of influence_token (int)
        self.active = Signal("active")  # active constraint index
        self.light = Signal("light")
        self.display = Signal("display")  # before/after, frame
        self.stroke = Signal("stroke")  # "begin", "end" (made an undo step), "noop", "cancel"
        self.params = Signal("params")  # where displayed parameters may change (ParamsChange)
        self.settings_changing = Signal("settings_changing")  # SettingsChange, before it
        self.settings = Signal("settings")  # graph and/or solver switched (SettingsChange)
