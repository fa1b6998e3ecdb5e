"""Small shared widgets: the colour bar with editable limits, the degree histogram."""

from __future__ import annotations

import numpy as np
from PyQt6.QtCore import QRectF, Qt, pyqtSignal
from PyQt6.QtGui import QColor, QImage, QPainter
from PyQt6.QtWidgets import QDoubleSpinBox, QHBoxLayout, QWidget

from appedit_viz.analysis.influence import colormap_lut


class ColourBar(QWidget):
    """A horizontal colour map strip between two spin boxes holding its limits."""

    limits_changed = pyqtSignal(float, float)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.cmap = "viridis"
        self.low = _spin(0.0)
        self.high = _spin(1.0)
        self.strip = _Strip(self)
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.low)
        lay.addWidget(self.strip, 1)
        lay.addWidget(self.high)
        self.low.valueChanged.connect(self._changed)
        self.high.valueChanged.connect(self._changed)

    def set_colormap(self, name: str) -> None:
        self.cmap = name
        self.strip.update()

    def set_limits(self, vmin: float, vmax: float) -> None:
        for box, v in ((self.low, vmin), (self.high, vmax)):
            box.blockSignals(True)
            box.setValue(v)
            box.blockSignals(False)
        self.strip.update()

    def limits(self) -> tuple[float, float]:
        return self.low.value(), self.high.value()

    def _changed(self) -> None:
        lo, hi = self.limits()
        if hi > lo:
            self.limits_changed.emit(lo, hi)
        self.strip.update()


def _spin(value: float) -> QDoubleSpinBox:
    box = QDoubleSpinBox()
    box.setRange(-10.0, 10.0)
    box.setDecimals(3)
    box.setSingleStep(0.05)
    box.setValue(value)
    return box


class _Strip(QWidget):
    def __init__(self, bar: ColourBar):
        super().__init__(bar)
        self.bar = bar
        self.setMinimumSize(80, 16)

    def paintEvent(self, _ev) -> None:  # noqa: N802 (Qt API)
        lut = np.ascontiguousarray(colormap_lut(self.bar.cmap)[None, :, :])
        img = QImage(lut.data, lut.shape[1], 1, 3 * lut.shape[1], QImage.Format.Format_RGB888)
        p = QPainter(self)
        p.drawImage(QRectF(self.rect()), img)
        p.end()


class Histogram(QWidget):
    """Bars of counts per value (the degree histogram of Table 1)."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.values = np.zeros(0, dtype=np.int64)
        self.counts = np.zeros(0, dtype=np.int64)
        self.setMinimumHeight(70)

    def set_data(self, values: np.ndarray, counts: np.ndarray) -> None:
        self.values, self.counts = np.asarray(values), np.asarray(counts)
        self.setToolTip("\n".join(f"degree {v}: {c}" for v, c in zip(values, counts,
                                                                    strict=True)))
        self.update()

    def paintEvent(self, _ev) -> None:  # noqa: N802 (Qt API)
        p = QPainter(self)
        p.fillRect(self.rect(), QColor("#24272b"))
        if self.counts.size:
            lo, hi = int(self.values.min()), int(self.values.max())
            n = hi - lo + 1
            w = self.width() / n
            top = float(self.counts.max())
            for v, c in zip(self.values, self.counts, strict=True):
                h = (self.height() - 14) * c / top
                p.fillRect(QRectF((v - lo) * w + 1, self.height() - 12 - h, max(w - 2, 1), h),
                           QColor("#6fa8dc"))
            p.setPen(QColor("#d0d0d0"))
            p.drawText(2, self.height() - 1, str(lo))
            p.drawText(self.rect(), Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignBottom,
                       str(hi))
        p.end()
