"""Running one solve for the document off the main thread (the painting Logic).

``run_solve`` only reads the propagator and the request snapshot, so it is
safe in a worker thread; the caller hands the result back to the document on
the main thread with ``Document.set_influence``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from appedit_viz.core.progress import Progress
from appedit_viz.core.propagation import Propagator
from appedit_viz.model.document import SolveRequest

PreviewSink = Callable[[int, np.ndarray], None]


def run_solve(
    propagator: Propagator, request: SolveRequest, progress: Progress,
    preview: PreviewSink | None = None, preview_interval: float = 0.1,
) -> np.ndarray:
    """Influences (C, N) for the request; previews at most every ``preview_interval`` s."""
    result = propagator.influence(request.constraints, progress=progress,
                                  preview_values=preview, preview_interval=preview_interval)
    return result.values
