"""The shared inspection state: which sample is probed and its graph neighbours.

Like the document's selection, it is one object every view draws: a click in
any view sets the probe here, and each view highlights the probe and its
neighbours (the paper's Fig. 3b) on ``changed``. Views never call each other.
"""

from __future__ import annotations

import numpy as np

from appedit_viz.analysis.graph_tools import Neighbourhood, neighbourhood
from appedit_viz.core.graph import AppearanceGraph
from appedit_viz.model.events import Signal


class Inspection:
    def __init__(self) -> None:
        self.current: Neighbourhood | None = None
        self.component: int | None = None  # a highlighted component label, if any
        self.changed = Signal("inspection")

    @property
    def sample(self) -> int | None:
        return None if self.current is None else self.current.sample

    def probe(self, graph: AppearanceGraph, sample: int) -> Neighbourhood:
        self.current = neighbourhood(graph, sample)
        self.changed.emit()
        return self.current

    def neighbour_mask(self, n: int) -> np.ndarray:
        out = np.zeros(n, dtype=bool)
        if self.current is not None:
            out[self.current.indices] = True
        return out

    def clear(self) -> None:
        if self.current is not None:
            self.current = None
            self.changed.emit()
