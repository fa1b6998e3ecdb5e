"""Graph inspection, the paper's Table-1 statistics and a cache of recent graphs.

Inspection answers the questions of the paper's Fig. 3b: which samples is
this one joined to, how strongly, and which components hold no paint (the
regions an edit can never reach, the paper's "undefined" regions).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from appedit_viz.core.graph import AppearanceGraph, GraphSettings
from appedit_viz.core.progress import Progress
from appedit_viz.core.propagation import Propagator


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


def unconstrained_components(graph: AppearanceGraph, painted: np.ndarray) -> np.ndarray:
    """Labels of the components that contain no painted sample (ascending)."""
    touched = np.unique(graph.components[np.asarray(painted, dtype=bool)])
    return np.setdiff1d(np.arange(graph.n_components), touched)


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


STAGES = ("features", "graph", "solver_setup", "solve", "edit")


def stage_timings(propagator: Propagator) -> dict[str, float]:
    """The propagator's last stage times in seconds, in pipeline order."""
    return {k: float(propagator.timings[k]) for k in STAGES if k in propagator.timings}


def cache_key(settings: GraphSettings) -> tuple[float, int, str]:
    """What the user varies in the graph panel: (alpha, neighbours, transfer)."""
    return (round(float(settings.alpha), 6), int(settings.neighbors), settings.transfer)


@dataclass
class _Entry:
    settings: GraphSettings
    graph: AppearanceGraph
    laplacian: object
    multigrid: object | None = None


@dataclass
class GraphCache:
    """Recently used graphs of one propagator, so moving alpha back is instant.

    The core ``Propagator`` keeps its last few graphs; this wrapper keeps more
    (``capacity``), with their Laplacians and multigrid hierarchies, and puts
    one back into the propagator when the user returns to its settings. It
    touches the propagator's caches only here, in one place.
    """

    propagator: Propagator
    capacity: int = 8
    entries: OrderedDict = field(default_factory=OrderedDict)
    hits: int = 0
    misses: int = 0

    def settings_for(self, alpha: float, neighbors: int, transfer: str) -> GraphSettings:
        return replace(self.propagator.settings.graph, alpha=float(alpha),
                       neighbors=int(neighbors), transfer=transfer)

    def remember(self) -> None:
        """Store the propagator's current graph (after it was built)."""
        p = self.propagator
        key = p.settings.graph
        if key not in p._graphs:
            return
        graph, lap = p._graphs[key]
        self.entries[cache_key(key)] = _Entry(key, graph, lap, p._multigrid.get(key))
        self.entries.move_to_end(cache_key(key))
        while len(self.entries) > self.capacity:
            self.entries.popitem(last=False)

    def select(self, settings: GraphSettings) -> bool:
        """Make ``settings`` the propagator's graph; True if it is ready without a build."""
        p = self.propagator
        p.settings.graph = settings
        if settings in p._graphs:
            self.hits += 1
            self.remember()
            return True
        entry = self.entries.get(cache_key(settings))
        if entry is None or entry.settings != settings:
            self.misses += 1
            return False
        p._graphs[settings] = (entry.graph, entry.laplacian)
        if entry.multigrid is not None:
            p._multigrid[settings] = entry.multigrid
        self.entries.move_to_end(cache_key(settings))
        self.hits += 1
        return True

    def build(self, settings: GraphSettings, progress: Progress | None = None) -> float:
        """Select and, if needed, build the graph (worker thread); returns seconds taken."""
        t0 = time.perf_counter()
        if not self.select(settings):
            self.propagator.graph(progress)
        self.remember()
        return time.perf_counter() - t0
