"""Dock panels: the constraint list and the edit parameters of the active constraint.

Both bind to the document (Slicer's Widget over Parameters): they read it,
change it only through its commands, and rebuild on its events.
"""

from __future__ import annotations

import math

import numpy as np
from PyQt6.QtCore import Qt, QTimer
from PyQt6.QtGui import QColor, QIcon, QPixmap
from PyQt6.QtWidgets import (
    QColorDialog,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSizePolicy,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from appedit_viz.model.document import Document
from appedit_viz.model.editschema import edit_schema

COLOUR_ROLE = Qt.ItemDataRole.UserRole + 1  # the colour its swatch icon shows
COUNTS_REFRESH_MS = 0  # counts are refreshed at the next event-loop turn, once
SCALE_STEPS = 100  # slider ticks per doubling: factor 2 ** ((v - CENTRE) / SCALE_STEPS)
SLIDER_DOUBLINGS = 1.5  # the slider spans x0.35 .. x2.8, so a drag stays fine; typing goes on
CENTRE = int(SCALE_STEPS * SLIDER_DOUBLINGS)  # the slider value of x1
TYPED_RANGE = (1 / 256, 256.0)


def swatch(colour: tuple[float, float, float], size: int = 14) -> QIcon:
    pm = QPixmap(size, size)
    pm.fill(QColor.fromRgbF(*colour))
    return QIcon(pm)


class ConstraintPanel(QWidget):
    """Add, rename (double-click), recolour, delete; counts; the current row is active."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("constraintPanel")
        self.doc: Document | None = None
        self.list = QListWidget()
        self.list.setObjectName("constraintList")
        self.list.setMinimumHeight(60)
        self.add_button = QPushButton("Add")
        self.colour_button = QPushButton("Colour...")
        self.delete_button = QPushButton("Delete")
        buttons = QHBoxLayout()
        for b in (self.add_button, self.colour_button, self.delete_button):
            buttons.addWidget(b)
        layout = QVBoxLayout(self)
        layout.addWidget(self.list)
        self.counts_label = QLabel()
        self.counts_label.setObjectName("constraintCounts")
        self.counts_label.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        layout.addWidget(self.counts_label)
        layout.addLayout(buttons)
        self._filling = False
        self._counts_timer = QTimer(self)
        self._counts_timer.setSingleShot(True)
        self._counts_timer.setInterval(COUNTS_REFRESH_MS)
        self._counts_timer.timeout.connect(self._refresh)
        self.add_button.clicked.connect(lambda: self.doc and self.doc.add_constraint())
        self.delete_button.clicked.connect(self._delete)
        self.colour_button.clicked.connect(self._recolour)
        self.list.currentRowChanged.connect(self._row_changed)
        self.list.itemChanged.connect(self._renamed)

    def set_document(self, doc: Document) -> None:
        self.doc = doc
        for sig in (doc.events.constraints, doc.events.active):
            sig.connect(self._refresh)
        # counts change with every paint event; a new label text re-lays out the whole
        # window (a frame of the 3-D view), so during a stroke they follow at its end
        doc.events.samples.connect(lambda *_: doc.stroke_active or self._counts_timer.start())
        doc.events.stroke.connect(lambda kind: kind != "begin" and self._counts_timer.start())
        self._refresh()

    def _refresh(self, *_args) -> None:
        self._filling = True
        doc = self.doc
        if self.list.count() != len(doc.constraints):
            self.list.clear()
            for _ in doc.constraints:
                item = QListWidgetItem()
                item.setFlags(item.flags() | Qt.ItemFlag.ItemIsEditable)
                self.list.addItem(item)
        for i, c in enumerate(doc.constraints):
            item = self.list.item(i)
            if item.text() != c.name:
                item.setText(c.name)
            if item.data(COLOUR_ROLE) != c.colour:
                item.setIcon(swatch(c.colour))
                item.setData(COLOUR_ROLE, c.colour)
            item.setToolTip(f"{c.count} samples painted")
            item.setData(Qt.ItemDataRole.UserRole, c.cid)
        if self.list.currentRow() != doc.active:
            self.list.setCurrentRow(doc.active)
        # one line, however many constraints: the dock keeps its height and buttons their place
        counts = "; ".join(f"{c.name}: {c.count} samples" for c in doc.constraints)
        text = counts or "no constraint yet: paint to create one"
        if self.counts_label.text() != text:
            self.counts_label.setText(text)
            self.counts_label.setToolTip(counts.replace("; ", "\n"))
        self._filling = False

    def counts(self) -> list[int]:
        return [c.count for c in self.doc.constraints]

    def _row_changed(self, row: int) -> None:
        if not self._filling and self.doc is not None and row >= 0:
            self.doc.set_active(row)

    def _renamed(self, item: QListWidgetItem) -> None:
        if self._filling or self.doc is None:
            return
        cid = item.data(Qt.ItemDataRole.UserRole)
        if cid is not None:
            self.doc.rename_constraint(int(cid), item.text().strip())

    def _delete(self) -> None:
        c = self.doc.active_constraint if self.doc else None
        if c is not None:
            self.doc.remove_constraint(c.cid)

    def _recolour(self) -> None:
        c = self.doc.active_constraint if self.doc else None
        if c is None:
            return
        colour = QColorDialog.getColor(QColor.fromRgbF(*c.colour), self, f"Colour of {c.name}")
        if colour.isValid():
            self.doc.recolour_constraint(c.cid, (colour.redF(), colour.greenF(), colour.blueF()))


class EditPanel(QWidget):
    """Edit values of the active constraint, generated from the model's schema.

    Per parameter group (``model.editschema``): a log slider per factor
    operation (scale, glossiness, chroma ...), a spin box per linear one
    (offset, hue) and, for RGB groups, a tint colour picker (per-channel
    scale). Values go to the document as merged commands: one drag, one undo.
    """

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("editPanel")
        self.doc: Document | None = None
        self.layout_ = QVBoxLayout(self)
        self.title = QLabel()
        self.layout_.addWidget(self.title)
        self.body = QWidget()
        self.layout_.addWidget(self.body)
        self.layout_.addStretch(1)
        self.sliders: dict[tuple[str, str], QSlider] = {}
        self.typed: dict[tuple[str, str], QDoubleSpinBox] = {}
        self.spins: dict[tuple[str, str], QDoubleSpinBox] = {}
        self.tints: dict[str, QPushButton] = {}
        self._syncing = False

    def set_document(self, doc: Document) -> None:
        self.doc = doc
        self._build()
        doc.events.active.connect(self._sync)
        doc.events.edits.connect(self._sync)
        doc.events.constraints.connect(self._sync)
        self._sync()

    def _build(self) -> None:
        self.body.deleteLater()
        self.body = QWidget()
        self.layout_.insertWidget(1, self.body)
        form = QVBoxLayout(self.body)
        form.setContentsMargins(0, 0, 0, 0)
        self.sliders, self.typed, self.spins, self.tints = {}, {}, {}, {}
        for g in edit_schema(self.doc.model):
            box = QGroupBox(g.group)
            box.setObjectName(f"group_{g.group}")
            rows = QFormLayout(box)
            for op in g.ops:
                if op.kind == "factor":
                    rows.addRow(op.op, self._slider_row(g.group, op.op))
                else:
                    step = (op.high - op.low) / 200
                    rows.addRow(op.op, self._spin(g.group, op.op, op.low, op.high, step))
            if g.is_rgb:
                tint = QPushButton("Tint...")
                tint.setObjectName(f"tint_{g.group}")
                tint.clicked.connect(lambda _=False, grp=g.group: self._pick_tint(grp))
                self.tints[g.group] = tint
                rows.addRow("colour", tint)
            form.addWidget(box)

    def _slider_row(self, group: str, op: str) -> QWidget:
        """A log-scale slider (x0.35 .. x2.8, 0.7 % per step) and a typed factor beside it."""
        w = QWidget()
        h = QHBoxLayout(w)
        h.setContentsMargins(0, 0, 0, 0)
        s = QSlider(Qt.Orientation.Horizontal)
        s.setObjectName(f"{op}_{group}")
        s.setRange(0, 2 * CENTRE)
        s.setSingleStep(1)
        s.setPageStep(SCALE_STEPS // 4)
        s.setValue(CENTRE)
        s.setToolTip("drag: x0.35 .. x2.8 (log scale); type any factor from 1/256 to 256")
        typed = QDoubleSpinBox()
        typed.setObjectName(f"{op}_{group}_value")
        typed.setRange(*TYPED_RANGE)
        typed.setDecimals(3)
        typed.setStepType(QDoubleSpinBox.StepType.AdaptiveDecimalStepType)
        typed.setPrefix("x")
        typed.setValue(1.0)
        typed.setKeyboardTracking(False)  # applied on Enter or focus out, not per keystroke
        s.valueChanged.connect(lambda v, g=group, o=op, t=typed: self._slider(g, o, v, t))
        s.sliderReleased.connect(lambda: self.doc.undo.seal())
        typed.valueChanged.connect(lambda v, g=group, o=op: self._typed(g, o, v))
        self.sliders[(group, op)] = s
        self.typed[(group, op)] = typed
        h.addWidget(s, 1)
        h.addWidget(typed)
        return w

    def _spin(self, key: str, op: str, low: float, high: float, step: float) -> QDoubleSpinBox:
        sp = QDoubleSpinBox()
        sp.setObjectName(f"{op}_{key}")
        sp.setRange(low, high)
        sp.setDecimals(3)
        sp.setSingleStep(step)
        sp.setValue(0.0)
        sp.valueChanged.connect(lambda v, k=key, o=op: self._spin_changed(k, o, v))
        self.spins[(key, op)] = sp
        return sp

    # -- user -> document -------------------------------------------------------------
    def _slider(self, group: str, op: str, v: int, typed: QDoubleSpinBox) -> None:
        factor = 2.0 ** ((v - CENTRE) / SCALE_STEPS)
        c = self.doc.active_constraint if self.doc else None
        if self._syncing or c is None:
            return
        self._show_typed(typed, factor)
        self._set(c.cid, group, op, None if v == CENTRE else factor, merge=True)

    def _typed(self, group: str, op: str, factor: float) -> None:
        c = self.doc.active_constraint if self.doc else None
        if self._syncing or c is None:
            return
        self._set(c.cid, group, op, None if factor == 1.0 else float(factor))
        self.doc.undo.seal()

    def _show_typed(self, typed: QDoubleSpinBox, factor: float) -> None:
        typed.blockSignals(True)
        typed.setValue(factor)
        typed.blockSignals(False)

    def _spin_changed(self, key: str, op: str, v: float) -> None:
        c = self.doc.active_constraint if self.doc else None
        if self._syncing or c is None:
            return
        self._set(c.cid, key, op, None if v == 0 else v, merge=True)

    def _pick_tint(self, group: str) -> None:
        c = self.doc.active_constraint
        if c is None:
            return
        start = QColor.fromRgbF(*np.clip(self._mean_colour(group), 0, 1))
        colour = QColorDialog.getColor(start, self, f"{group} of {c.name}")
        if colour.isValid():
            self.set_tint(group, (colour.redF(), colour.greenF(), colour.blueF()))

    def _mean_colour(self, group: str) -> np.ndarray:
        c = self.doc.active_constraint
        cols = list(self.doc.model.columns(group))
        rows = c.samples if c is not None and c.count else slice(None)
        return self.doc.dataset.params[rows][:, cols].mean(axis=0)

    def set_tint(self, group: str, rgb: tuple[float, float, float]) -> None:
        """Per-channel scale that maps the constraint's mean colour to ``rgb``."""
        c = self.doc.active_constraint
        factors = np.clip(np.asarray(rgb) / np.maximum(self._mean_colour(group), 1e-4),
                          1e-3, 1e3)
        self._set(c.cid, group, "scale", [float(f) for f in factors])
        self.doc.undo.seal()

    def _set(self, cid: int, key: str, op: str, value, merge: bool = False) -> None:
        try:
            self.doc.set_edit(cid, key, op, value, merge=merge)
        except ValueError as err:
            self.title.setText(f"<span style='color:#c33'>{err}</span>")

    # -- document -> widgets ------------------------------------------------------------
    def _sync(self, *_args) -> None:
        c = self.doc.active_constraint
        self.body.setEnabled(c is not None)
        self.title.setText(f"Edit of <b>{c.name}</b>" if c else "No active constraint")
        self._syncing = True
        try:
            for (group, op), slider in self.sliders.items():
                value = (c.edits.get(group, {}).get(op) if c else None) or [1.0]
                mean = float(np.exp(np.mean(np.log(value))))
                slider.setValue(int(round(CENTRE + SCALE_STEPS * math.log2(mean))))
                self._show_typed(self.typed[(group, op)], mean)
            for (key, op), sp in self.spins.items():
                value = (c.edits.get(key, {}).get(op) if c else None) or [0.0]
                sp.setValue(float(np.mean(value)))
        finally:
            self._syncing = False


def materials_note(count: int, unused, warnings) -> str:
    """How many materials, the files the reader did not use, and its warnings (a resized
    map, an ignored EXIF orientation): for one material as for several."""
    parts = ["one material" if count < 2 else f"{count} materials"]
    if unused:
        parts.append("not used: " + ", ".join(map(str, unused)))
    return "; ".join(parts + [str(w) for w in warnings])


class MaterialsPanel(QWidget):
    """The materials a file holds (``metadata["materials"]``), with where their parameters
    came from; choosing one selects its samples in every linked view."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.doc: Document | None = None
        self.list = QListWidget()
        self.list.setObjectName("materialsList")
        self.list.currentRowChanged.connect(self._select)
        self.note = QLabel()
        self.note.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.addWidget(self.list)
        layout.addWidget(self.note)

    def set_document(self, doc: Document) -> None:
        self.doc = None  # no selection while the list is refilled
        self.list.clear()
        meta = doc.dataset.metadata
        names = [str(n) for n in meta.get("materials") or ()]
        material = doc.dataset.extras.get("material")
        sources = [str(s) for s in meta.get("provenance") or ()]
        for k, name in enumerate(names):
            count = int((material == k).sum()) if material is not None else doc.n_samples
            item = QListWidgetItem(f"{name}  ({count} samples)")
            item.setToolTip("\n".join(s for s in sources if s.startswith(name + ":")))
            self.list.addItem(item)
        self.note.setText(materials_note(len(names), meta.get("unused_files") or (),
                                         meta.get("warnings") or ()))
        self.doc = doc

    def _select(self, row: int) -> None:
        material = self.doc.dataset.extras.get("material") if self.doc else None
        if material is not None and row >= 0:
            self.doc.selection.update(np.flatnonzero(material == row), "replace")
