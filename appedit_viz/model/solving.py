"""Running one solve for the document off the main thread (the painting Logic).

``run_solve`` only reads the propagator and the request snapshot, so it is
safe in a worker thread; the caller hands the result back to the document on
the main thread with ``Document.set_influence``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from appedit_viz.core.progress import Progress
from appedit_viz.core.propagation import Propagator
from appedit_viz.model.document import SolveRequest

PreviewSink = Callable[[int, np.ndarray], None]


def kept_samples(components: np.ndarray, constraint_samples: list[np.ndarray]) -> np.ndarray:
    """The samples the core keeps in the system: those in a painted component."""
    painted = np.zeros(len(components), dtype=bool)
    for s in constraint_samples:
        painted[s] = True
    return np.flatnonzero(np.isin(components, np.unique(components[painted])))


def run_solve(
    propagator: Propagator, request: SolveRequest, progress: Progress,
    preview: PreviewSink | None = None, preview_interval: float = 0.1,
) -> np.ndarray:
    """Influences (C, N) for the request; previews at most every ``preview_interval`` s."""
    graph = propagator.graph(progress)
    kept = kept_samples(graph.components, [c.samples for c in request.constraints])
    n = graph.n_samples
    last = [time.perf_counter()]

    def on_iteration(it: int, x: np.ndarray, residuals: np.ndarray) -> None:
        now = time.perf_counter()
        if preview is None or now - last[0] < preview_interval:
            return
        last[0] = now
        values = np.zeros((x.shape[1], n))
        values[:, kept] = np.clip(x.T, 0.0, 1.0)
        preview(it, values)

    result = propagator.influence(request.constraints, preview=on_iteration, progress=progress)
    return result.values
