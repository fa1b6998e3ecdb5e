"""The document's stored influences: per sample, or per graph node of a reduction.

A solve on appearance nodes (core/reduction.py) gives one value per node;
its samples' values are copies (``Reduction.scatter``). Kept per node, a
preview costs the nodes it changed, not the millions of texels of a texture
set: views that draw per node or per appearance unit read ``node_row``, and
the per-sample rows are scattered only when someone reads them
(``sample_row``), once per stored row.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from appedit_viz.core.reduction import Reduction

HISTORY = 16  # node changes remembered for views that catch up (``NodeHistory``)


class StoredInfluences:
    """Influence rows by constraint id (a read-only snapshot: changes make a new one).

    With ``reduction``, every row is held per node (``nodes``) and the
    per-sample rows are a cache filled on first read; without, per sample only.
    """

    def __init__(self, samples: dict[int, np.ndarray] | None = None,
                 reduction: Reduction | None = None,
                 nodes: dict[int, np.ndarray] | None = None) -> None:
        self.reduction = reduction
        self.nodes: dict[int, np.ndarray] = dict(nodes or {}) if reduction is not None else {}
        self._samples: dict[int, np.ndarray] = dict(samples or {})

    def __contains__(self, cid: int) -> bool:
        return cid in self.nodes or cid in self._samples

    def __iter__(self) -> Iterator[int]:
        return iter(self.nodes if self.reduction is not None else self._samples)

    def __len__(self) -> int:
        return len(self.nodes if self.reduction is not None else self._samples)

    def sample_row(self, cid: int) -> np.ndarray | None:
        """(N,) influences of ``cid`` on every sample, or None if not stored."""
        row = self._samples.get(cid)
        if row is None and cid in self.nodes:
            row = np.take(self.nodes[cid], self.reduction.node_of)
            row.setflags(write=False)
            self._samples[cid] = row
        return row

    def node_row(self, cid: int) -> np.ndarray | None:
        """(M,) influences of ``cid`` on the nodes of ``reduction``, or None."""
        return self.nodes.get(cid)

    def with_node_rows(self, cids: list[int], values: np.ndarray) -> StoredInfluences:
        """A new snapshot whose rows of ``cids`` are the node rows ``values`` (C, M)."""
        nodes = dict(self.nodes)
        for cid, row in zip(cids, values, strict=True):
            nodes[cid] = row
        return StoredInfluences(None, self.reduction, nodes)

    def same_rows(self, other: StoredInfluences) -> bool:
        """Whether both hold the very same row objects (no copy was compared)."""
        return (self is other or (self.reduction is other.reduction and list(self) == list(other)
                                  and all(self._row(c) is other._row(c) for c in self)))

    def _row(self, cid: int) -> np.ndarray | None:
        return self.nodes.get(cid) if self.reduction is not None else self._samples.get(cid)


def node_rows(values: np.ndarray) -> list[np.ndarray]:
    """Read-only float64 copies of the rows of a (C, M) array."""
    out = []
    for row in np.asarray(values, dtype=np.float64):
        row = np.array(row)  # the caller may write its array again
        row.setflags(write=False)
        out.append(row)
    return out


class NodeHistory:
    """Which nodes the last few influence changes touched, by ``influence_token``.

    A view that drew the document at token t asks ``since(t)``: the union of
    the nodes changed after t if every change since was a node-row change on
    one reduction, else None (anything may have changed: redraw all).
    """

    def __init__(self) -> None:
        self._entries: list[tuple[int, Reduction, np.ndarray]] = []  # (token after, red, nodes)
        self._reset_at = 0

    def reset(self, token: int) -> None:
        """A change of unknown extent happened at ``token``."""
        self._entries.clear()
        self._reset_at = token

    def add(self, token: int, reduction: Reduction, nodes: np.ndarray) -> None:
        self._entries.append((token, reduction, nodes))
        if len(self._entries) > HISTORY:
            self._reset_at = self._entries.pop(0)[0]

    def since(self, token: int, reduction: Reduction) -> np.ndarray | None:
        """Nodes of ``reduction`` changed after ``token``, or None if unknown."""
        if token < self._reset_at:
            return None
        later = [e for e in self._entries if e[0] > token]
        if any(red is not reduction for _, red, _ in later):
            return None
        if not later:
            return np.empty(0, dtype=np.int64)
        if len(later) == 1:
            return later[0][2]
        mask = np.zeros(reduction.n_nodes, dtype=bool)
        for _, _, nodes in later:
            mask[nodes] = True
        return np.flatnonzero(mask)
