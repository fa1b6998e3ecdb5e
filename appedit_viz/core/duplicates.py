"""How many samples share one appearance: a check of the data, not a repair.

Texture maps are quantised (8 bits per channel), so a captured material can
hold a million samples with only a few hundred distinct parameter rows (the
ambientCG Metal030 set at 1K: 1,048,576 samples, 659 distinct rows). When more
than k samples share a feature vector, each one's k nearest neighbours are
copies at distance 0: the copies form components of their own (15,976 on that
set, the largest 2 % of the samples) and an edit painted on one appearance
does not reach similar ones. ``copies_hint`` says so where the graph is built;
a large enough alpha (Eq. 5) joins copies by position.

Joining each group of copies by a tree and the groups member to member was
tried and left out: the copies' influences then differed by up to 0.24 on a
quantised test curve, because the copies followed their own chains across the
groups. Solving once per distinct appearance is the sound way: that is the
appearance reduction (core/reduction.py), the default pipeline; this check
now only speaks for the per-sample pipeline (``--per-sample``).
"""

from __future__ import annotations

import numpy as np

HASH_SEED = 0x5EED


def copy_counts(points: np.ndarray) -> tuple[int, int]:
    """(distinct rows, largest number of identical rows), by a 64-bit hash of each
    row (about 0.1 s per million rows; a collision can only merge two rows)."""
    points = np.ascontiguousarray(points)
    if len(points) == 0:
        return 0, 0
    _, counts = np.unique(_row_hashes(points), return_counts=True)
    return int(len(counts)), int(counts.max())


def copies_hint(n_samples: int, n_components: int, distinct: int, most: int,
                neighbors: int) -> str:
    """A sentence for the user when copies split the graph, else ''."""
    if n_components <= 1 or most <= neighbors:
        return ""
    return (f"only {distinct} distinct appearances among {n_samples} samples (up to {most} "
            f"copies of one; quantised maps?): copies find only each other, which splits the "
            f"graph into {n_components} components; a larger alpha (space-time) lets neighbours "
            f"cross between appearances by position")


def _row_hashes(points: np.ndarray) -> np.ndarray:
    """A 64-bit hash of each row's bytes (multiply-add with wraparound)."""
    words = np.ascontiguousarray(points).view(np.uint8).reshape(len(points), -1)
    pad = (-words.shape[1]) % 4
    if pad:
        words = np.hstack([words, np.zeros((len(words), pad), dtype=np.uint8)])
    words = words.view(np.uint32).astype(np.uint64)
    rng = np.random.default_rng(HASH_SEED)
    multipliers = rng.integers(1, 2**63, size=words.shape[1], dtype=np.uint64) | np.uint64(1)
    with np.errstate(over="ignore"):
        return words @ multipliers
