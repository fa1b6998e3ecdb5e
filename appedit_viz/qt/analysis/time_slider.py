"""The time slider: frame, play/pause, step with the arrow keys, fps, loop.

A click on the groove jumps to that frame (no page steps). Frame stepping has
window-wide shortcuts of its own (Alt+Left / Alt+Right and , / ., as napari's
dims slider), so it works whatever has the focus and never moves an edit slider.

It drives ``AnalysisContext.set_frame``; every view follows through the
context's ``frame_changed`` and the document's display event.
"""

from __future__ import annotations

from PyQt6.QtCore import Qt, QTimer
from PyQt6.QtGui import QKeySequence, QShortcut
from PyQt6.QtWidgets import (
    QCheckBox,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QSlider,
    QStyle,
    QStyleOptionSlider,
    QWidget,
)

from appedit_viz.analysis.timeline import frame_label
from appedit_viz.qt.analysis.context import AnalysisContext

STEP_KEYS = {-1: ("Alt+Left", ","), 1: ("Alt+Right", ".")}


class JumpSlider(QSlider):
    """A slider whose groove click sets the value under the mouse, then drags from there."""

    def mousePressEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        if ev.button() == Qt.MouseButton.LeftButton:
            opt = QStyleOptionSlider()
            self.initStyleOption(opt)
            handle = self.style().subControlRect(QStyle.ComplexControl.CC_Slider, opt,
                                                 QStyle.SubControl.SC_SliderHandle, self)
            if not handle.contains(ev.position().toPoint()):
                self.setValue(self.value_at(ev.position().x()))
        super().mousePressEvent(ev)

    def value_at(self, x: float) -> int:
        opt = QStyleOptionSlider()
        self.initStyleOption(opt)
        groove = self.style().subControlRect(QStyle.ComplexControl.CC_Slider, opt,
                                             QStyle.SubControl.SC_SliderGroove, self)
        handle = self.style().subControlRect(QStyle.ComplexControl.CC_Slider, opt,
                                             QStyle.SubControl.SC_SliderHandle, self)
        span = groove.width() - handle.width()
        pos = int(x - groove.x() - handle.width() / 2)
        return QStyle.sliderValueFromPosition(self.minimum(), self.maximum(), pos, max(span, 1),
                                              opt.upsideDown)


class TimeSlider(QWidget):
    def __init__(self, ctx: AnalysisContext, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("timeSlider")
        self.ctx = ctx
        self.slider = JumpSlider(Qt.Orientation.Horizontal)
        self.slider.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.play = QPushButton("Play")
        self.play.setCheckable(True)
        self.fps = QDoubleSpinBox()
        self.fps.setRange(0.1, 120.0)
        self.fps.setSuffix(" fps")
        self.loop = QCheckBox("loop")
        self.label = QLabel()
        self.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Maximum)
        lay = QHBoxLayout(self)
        for w in (self.play, self.slider, self.label, self.fps, self.loop):
            lay.addWidget(w, 1 if w is self.slider else 0)
        self.shortcuts = []
        for step, keys in STEP_KEYS.items():
            for key in keys:
                sc = QShortcut(QKeySequence(key), self, context=Qt.ShortcutContext.WindowShortcut)
                sc.activated.connect(lambda s=step: self.step(s))
                self.shortcuts.append(sc)
        self.timer = QTimer(self)
        self.timer.timeout.connect(self._tick)
        self.slider.valueChanged.connect(self.ctx.set_frame)
        self.play.toggled.connect(self.set_playing)
        self.fps.valueChanged.connect(self._fps)
        self.loop.toggled.connect(self._loop)
        ctx.document_changed.connect(self._document)
        ctx.frame_changed.connect(self._frame)
        ctx.params_changed.connect(lambda tool: self._document() if tool == "time" else None)

    def _document(self) -> None:
        doc, tl, p = self.ctx.doc, self.ctx.timeline, self.ctx.params.time
        if doc is None:  # a layout applied before any document opened
            return
        tl.set_fps(p.fps)
        tl.loop = p.loop
        for w in (self.slider, self.fps, self.loop):
            w.blockSignals(True)
        self.slider.setRange(0, tl.n_frames - 1)
        self.slider.setValue(tl.frame)
        self.fps.setValue(p.fps)
        self.loop.setChecked(p.loop)
        for w in (self.slider, self.fps, self.loop):
            w.blockSignals(False)
        self.setEnabled(tl.n_frames > 1)
        self.label.setText(frame_label(doc.dataset, tl.frame))

    def _frame(self, f: int) -> None:
        self.slider.blockSignals(True)
        self.slider.setValue(f)
        self.slider.blockSignals(False)
        self.label.setText(frame_label(self.ctx.doc.dataset, f))

    def set_playing(self, on: bool) -> None:
        tl = self.ctx.timeline
        tl.playing = bool(on) and tl.n_frames > 1
        self.play.blockSignals(True)
        self.play.setChecked(tl.playing)
        self.play.blockSignals(False)
        self.play.setText("Pause" if tl.playing else "Play")
        if tl.playing:
            self.timer.start(tl.interval_ms)
        else:
            self.timer.stop()

    def _tick(self) -> None:
        tl = self.ctx.timeline
        self.ctx.set_frame(tl.tick())
        if not tl.playing:
            self.set_playing(False)

    def _fps(self, v: float) -> None:
        self.ctx.params.time.fps = float(v)
        self.ctx.timeline.set_fps(v)
        if self.timer.isActive():
            self.timer.setInterval(self.ctx.timeline.interval_ms)

    def _loop(self, on: bool) -> None:
        self.ctx.params.time.loop = bool(on)
        self.ctx.timeline.loop = bool(on)

    def step(self, step: int) -> None:
        """One frame back (-1) or on (+1)."""
        if self.ctx.doc is not None and self.ctx.timeline.n_frames > 1:
            self.ctx.set_frame(self.ctx.timeline.step(step))

    def keyPressEvent(self, ev) -> None:  # noqa: N802 (Qt API)
        step = {Qt.Key.Key_Right: 1, Qt.Key.Key_Left: -1}.get(ev.key())
        if step is not None:
            self.step(step)
        elif ev.key() == Qt.Key.Key_Space:
            self.set_playing(not self.ctx.timeline.playing)
        else:
            super().keyPressEvent(ev)
