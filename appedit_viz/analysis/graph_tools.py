"""Graph inspection, the paper's Table-1 statistics and a cache of recent graphs.

Inspection answers the questions of the paper's Fig. 3b: which samples is
this one joined to, how strongly, and which components hold no paint (the
regions an edit can never reach, the paper's "undefined" regions).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from appedit_viz.core.graph import AppearanceGraph, GraphSettings
from appedit_viz.core.progress import Progress
from appedit_viz.core.propagation import Propagator
from appedit_viz.core.system import unconstrained_components


@dataclass
class Neighbourhood:
    """One sample's neighbours, strongest edge first."""

    sample: int
    indices: np.ndarray
    weights: np.ndarray


def neighbourhood(graph: AppearanceGraph, sample: int) -> Neighbourhood:
    if not 0 <= sample < graph.n_samples:
        raise ValueError(f"sample {sample} outside [0, {graph.n_samples - 1}]")
    idx, w = graph.neighbors_of(int(sample))
    order = np.argsort(-w, kind="stable")
    return Neighbourhood(int(sample), idx[order], w[order])


def painted_mask(masks: Sequence[np.ndarray], n: int) -> np.ndarray:
    out = np.zeros(n, dtype=bool)
    for m in masks:
        out |= np.asarray(m, dtype=bool)
    return out


def unconstrained_samples(graph: AppearanceGraph, painted: np.ndarray) -> np.ndarray:
    """Mask of the samples no edit can reach with the current paint."""
    return np.isin(graph.components, unconstrained_components(graph, painted))


def component_samples(graph: AppearanceGraph, label: int) -> np.ndarray:
    if not 0 <= label < graph.n_components:
        raise ValueError(f"component {label} outside [0, {graph.n_components - 1}]")
    return np.flatnonzero(graph.components == label)


def component_sizes(graph: AppearanceGraph) -> np.ndarray:
    return np.bincount(graph.components, minlength=graph.n_components)


def degree_histogram(graph: AppearanceGraph) -> tuple[np.ndarray, np.ndarray]:
    """(degrees, counts) for every degree that occurs, ascending."""
    counts = np.bincount(graph.degree)
    degrees = np.flatnonzero(counts)
    return degrees, counts[degrees]


def table1_stats(graph: AppearanceGraph, painted: np.ndarray) -> dict:
    """The paper's Table 1 columns that describe the graph and the system."""
    degrees, counts = degree_histogram(graph)
    return {
        "samples": graph.n_samples,
        "nnz_A": graph.nnz_system,
        "components": graph.n_components,
        "unconstrained_components": int(len(unconstrained_components(graph, painted))),
        "degree_min": int(degrees[0]),
        "degree_mean": float(graph.degree.mean()),
        "degree_max": int(degrees[-1]),
        "degree_histogram": {int(d): int(c) for d, c in zip(degrees, counts, strict=True)},
    }


STAGES = ("distinct", "features", "reduction", "graph", "solver_setup", "solve", "edit")


def stage_timings(propagator: Propagator) -> dict[str, float]:
    """The propagator's last stage times in seconds, in pipeline order."""
    return {k: float(propagator.timings[k]) for k in STAGES if k in propagator.timings}


def cache_key(settings: GraphSettings) -> tuple[float, int, str]:
    """What the user varies in the graph panel: (alpha, neighbours, transfer)."""
    return (round(float(settings.alpha), 6), int(settings.neighbors), settings.transfer)


@dataclass
class GraphCache:
    """Recently used graphs of one propagator, so moving alpha back is instant.

    The propagator's own least-recently-used cache (graphs with their
    Laplacians and multigrid hierarchies), widened to ``capacity``; this
    wrapper selects settings and counts hits for the graph panel.
    """

    propagator: Propagator
    capacity: int = 8
    hits: int = 0
    misses: int = 0

    def __post_init__(self) -> None:
        self.propagator.graph_capacity = max(self.propagator.graph_capacity, self.capacity)

    @property
    def entries(self) -> list[GraphSettings]:
        return self.propagator.cached_graphs()

    def settings_for(self, alpha: float, neighbors: int, transfer: str) -> GraphSettings:
        return replace(self.propagator.settings.graph, alpha=float(alpha),
                       neighbors=int(neighbors), transfer=transfer)

    def count(self, settings: GraphSettings) -> bool:
        """Count switching to ``settings`` as a hit or a miss; True if its graph is cached."""
        ready = self.propagator.has_graph(settings)
        if ready:
            self.hits += 1
        else:
            self.misses += 1
        return ready

    def select(self, settings: GraphSettings) -> bool:
        """Make ``settings`` the propagator's graph; True if it is ready without a build.

        For a bare propagator; a document's graph is switched by its own command.
        """
        ready = self.count(settings)
        self.propagator.settings.graph = settings
        return ready

    def build(self, settings: GraphSettings, progress: Progress | None = None) -> float:
        """Select and, if needed, build the graph (worker thread); returns seconds taken."""
        t0 = time.perf_counter()
        if not self.select(settings):
            self.propagator.graph(progress)
        return time.perf_counter() - t0
