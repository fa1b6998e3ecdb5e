"""Scores of influence functions against ground-truth region labels.

Each constraint claims the labels under its strokes (a constraint may span
several regions, as the red one of the paper's Fig. 12 spans gown, shoes,
face and hair); a label under two constraints' strokes goes to the one
that painted more of it. A scored sample is right when its strongest
influence (``MethodInfluence.assignment``) is a constraint that claims its
label; a sample no constraint reaches is wrong. Only labels some constraint
claims are scored, and only samples with ``blend <= max_blend`` when a blend
map is given (pure samples: a boundary texel has no single right answer).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from appedit_viz.core.edits import Constraint


def claimed_labels(labels: np.ndarray, constraints: Sequence[Constraint]) -> dict[int, int]:
    """label -> the constraint that painted most samples of it."""
    best: dict[int, tuple[int, int]] = {}
    for c, con in enumerate(constraints):
        values, counts = np.unique(labels[con.samples], return_counts=True)
        for v, k in zip(values.tolist(), counts.tolist(), strict=True):
            if v not in best or k > best[v][1]:
                best[v] = (c, k)
    return {v: c for v, (c, _) in sorted(best.items())}


def score(assignment: np.ndarray, labels: np.ndarray, constraints: Sequence[Constraint],
          blend: np.ndarray | None = None, max_blend: float = 0.02) -> dict:
    """Per-class accuracy, the worst class and the overall accuracy."""
    labels = np.asarray(labels).ravel()
    if labels.shape != assignment.shape:
        raise ValueError(f"labels have {labels.size} entries, the data {assignment.size} samples")
    owner = claimed_labels(labels, constraints)
    scored = np.ones(labels.shape, dtype=bool) if blend is None else (
        np.asarray(blend).ravel() <= max_blend)
    per_class: dict[str, dict] = {}
    right_total = count_total = 0
    for label, c in owner.items():
        mask = scored & (labels == label)
        count = int(mask.sum())
        if count == 0:
            continue
        right = int((assignment[mask] == c).sum())
        per_class[str(label)] = {"constraint": constraints[c].name, "samples": count,
                                 "accuracy": right / count}
        right_total += right
        count_total += count
    worst = min(per_class, key=lambda k: per_class[k]["accuracy"]) if per_class else None
    return {
        "per_class": per_class,
        "worst_class": None if worst is None else int(worst),
        "worst_accuracy": None if worst is None else per_class[worst]["accuracy"],
        "accuracy": right_total / count_total if count_total else None,
        "scored_samples": count_total,
        "max_blend": None if blend is None else max_blend,
    }
