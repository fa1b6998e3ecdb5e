"""Commands on the document and a bounded undo stack (glue's command pattern).

A command knows how to do and undo one change and does both through the
document's writers (``write_masks``, ``write_edit`` ...), which keep the
caches consistent and announce the change; it never touches document state
itself. Undo stores deltas: a stroke keeps only the sample indices it
changed, an edit keeps the old and new value. Nothing copies a dataset.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from appedit_viz.model.events import Signal

if TYPE_CHECKING:
    from appedit_viz.core.graph import GraphSettings
    from appedit_viz.model.document import ConstraintState, Document


class Command:
    """One undoable change. ``redo`` applies it, ``undo`` reverts it exactly."""

    label = ""

    def redo(self, doc: Document) -> None:
        raise NotImplementedError

    def undo(self, doc: Document) -> None:
        raise NotImplementedError

    def merge(self, other: Command) -> bool:
        """Absorb ``other`` (the next command) into this one; True if done."""
        return False


class MaskChange(Command):
    """Samples set to ``value`` in constraint ``cid``, for each (cid, indices, value)."""

    def __init__(self, changes: list[tuple[int, np.ndarray, bool]], erase: bool = False):
        self.changes = changes
        self.label = "erase" if erase else "stroke"

    @property
    def n_changed(self) -> int:
        return int(sum(len(idx) for _, idx, _ in self.changes))

    def redo(self, doc):
        doc.write_masks(self.changes)

    def undo(self, doc):
        doc.write_masks([(cid, idx, not value) for cid, idx, value in reversed(self.changes)])


class SetEdit(Command):
    """One operation's value on one parameter/group of one constraint (None = absent)."""

    def __init__(self, cid: int, key: str, op: str, old, new, mergeable: bool = False):
        self.cid, self.key, self.op, self.old, self.new = cid, key, op, old, new
        self.mergeable = mergeable
        self.label = f"edit {key} {op}"

    def redo(self, doc):
        doc.write_edit(self.cid, self.key, self.op, self.new)

    def undo(self, doc):
        doc.write_edit(self.cid, self.key, self.op, self.old)

    def merge(self, other):
        same = (isinstance(other, SetEdit) and other.mergeable and self.mergeable
                and (other.cid, other.key, other.op) == (self.cid, self.key, self.op))
        if same:
            self.new = other.new
        return same


class AddConstraint(Command):
    label = "add constraint"

    def __init__(self, state: ConstraintState, index: int):
        self.state, self.index = state, index

    def redo(self, doc):
        doc.insert_constraint(self.state, self.index)

    def undo(self, doc):
        doc.take_constraint(self.state)


class RemoveConstraint(AddConstraint):
    """The removed state object (its mask and edits) is kept for undo, not copied."""

    label = "remove constraint"

    def redo(self, doc):
        AddConstraint.undo(self, doc)

    def undo(self, doc):
        AddConstraint.redo(self, doc)


class SetConstraintAttr(Command):
    """Rename or recolour: no effect on the solution, so no re-solve."""

    def __init__(self, cid: int, attr: str, old, new):
        self.cid, self.attr, self.old, self.new = cid, attr, old, new
        self.label = f"{'rename' if attr == 'name' else 'recolour'} constraint"

    def redo(self, doc):
        doc.write_constraint_attr(self.cid, self.attr, self.new)

    def undo(self, doc):
        doc.write_constraint_attr(self.cid, self.attr, self.old)


class SetSettings(Command):
    """Graph and solver settings, as (graph, solver) before and after."""

    def __init__(self, old: tuple[GraphSettings, str], new: tuple[GraphSettings, str]):
        self.old, self.new = old, new
        self.label = "graph settings" if old[0] != new[0] else "solver"

    def redo(self, doc):
        doc.write_settings(*self.new)

    def undo(self, doc):
        doc.write_settings(*self.old)


class UndoStack:
    """Bounded history; pushing after an undo drops the redo branch."""

    def __init__(self, limit: int = 200):
        self.limit = int(limit)
        self._done: list[Command] = []
        self._undone: list[Command] = []
        self.changed = Signal("undo")

    def push(self, command: Command) -> None:
        self._undone.clear()
        if not (self._done and self._done[-1].merge(command)):
            self._done.append(command)
            del self._done[: max(0, len(self._done) - self.limit)]
        self.changed.emit()

    def undo(self, doc: Document) -> bool:
        if not self._done:
            return False
        cmd = self._done.pop()
        cmd.undo(doc)
        self._undone.append(cmd)
        self.changed.emit()
        return True

    def redo(self, doc: Document) -> bool:
        if not self._undone:
            return False
        cmd = self._undone.pop()
        cmd.redo(doc)
        self._done.append(cmd)
        self.changed.emit()
        return True

    def clear(self) -> None:
        """Forget every step (an opened session starts a fresh history)."""
        self._done.clear()
        self._undone.clear()
        self.changed.emit()

    def seal(self) -> None:
        """Stop the last command from merging with the next (end of a slider drag)."""
        if self._done and hasattr(self._done[-1], "mergeable"):
            self._done[-1].mergeable = False

    @property
    def can_undo(self) -> bool:
        return bool(self._done)

    @property
    def can_redo(self) -> bool:
        return bool(self._undone)

    @property
    def top(self) -> Command | None:
        """The command ``undo`` would revert next."""
        return self._done[-1] if self._done else None

    @property
    def redo_top(self) -> Command | None:
        """The command ``redo`` would apply next."""
        return self._undone[-1] if self._undone else None

    @property
    def undo_label(self) -> str:
        return self._done[-1].label if self._done else ""

    @property
    def redo_label(self) -> str:
        return self._undone[-1].label if self._undone else ""

    def __len__(self) -> int:
        return len(self._done)
