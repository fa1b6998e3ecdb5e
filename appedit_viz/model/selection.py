"""The one selection every linked view draws and edits (glue's subset idea).

A selection is a set of sample indices plus how a new pick combines with it;
views set it through ``update`` and redraw on ``changed``, never talking to
each other.
"""

from __future__ import annotations

import numpy as np

from appedit_viz.model.events import Signal

MODES = ("replace", "add", "remove", "intersect")


class Selection:
    def __init__(self, n_samples: int):
        self.n_samples = int(n_samples)
        self.mask = np.zeros(self.n_samples, dtype=bool)
        self.mode = "replace"
        self.changed = Signal("selection")

    @property
    def indices(self) -> np.ndarray:
        return np.flatnonzero(self.mask)

    def update(self, indices: np.ndarray, mode: str | None = None) -> None:
        mode = mode or self.mode
        if mode not in MODES:
            raise ValueError(f"unknown selection mode '{mode}' (known: {', '.join(MODES)})")
        pick = np.zeros(self.n_samples, dtype=bool)
        pick[np.asarray(indices, dtype=np.int64)] = True
        new = {"replace": pick, "add": self.mask | pick, "remove": self.mask & ~pick,
               "intersect": self.mask & pick}[mode]
        if not np.array_equal(new, self.mask):
            self.mask = new
            self.changed.emit()

    def clear(self) -> None:
        self.update(np.empty(0, dtype=np.int64), "replace")
