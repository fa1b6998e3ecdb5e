"""The headless demo: make the built-in material, paint one patch, propagate.

It prints the report and scores the result against the generator's ground
truth, so a new user sees in one command that edits reach every patch of
the painted material and nothing else.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from appedit_viz.core.edits import Constraint, parse_edit
from appedit_viz.core.propagation import Propagator
from appedit_viz.materials import check_material, save_material
from appedit_viz.plugins import demo_generator


def demo_strokes(dataset) -> list[Constraint]:
    """One stroke on a single paint patch, one on the background."""
    model = check_material(dataset)
    patch = dataset.extras["patch"]
    labels = dataset.extras["labels"]
    first = np.flatnonzero(patch == 0)
    paint = first[:: max(1, len(first) // 25)]
    background = np.flatnonzero(labels == 0)[:: 997][:25]
    return [
        Constraint("gold paint", paint, parse_edit(model, {
            "kd": {"scale": [1.4, 1.0, 0.4]}, "ks": {"scale": 2.0}, "alpha": {"scale": 0.5},
        })),
        Constraint("keep background", background, []),
    ]


def run_headless_demo(out_dir: str | None = None) -> int:
    out = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="appedit-demo-"))
    out.mkdir(parents=True, exist_ok=True)
    dataset = demo_generator("patches")()
    model = check_material(dataset)
    save_material(out / "patches.npz", dataset)
    constraints = demo_strokes(dataset)
    prop = Propagator(dataset, model)
    edited, influence, report = prop.run(constraints)
    save_material(out / "patches_edited.npz", edited)

    labels = dataset.extras["labels"]
    reached = influence.values[0] > 0.5
    accuracy = float(np.mean(reached == (labels == 1)))
    patches = dataset.extras["patch"]
    n_patches = int(patches.max() + 1)
    touched = sum(bool(reached[patches == k].mean() > 0.9) for k in range(n_patches))
    report["ground_truth"] = {"accuracy": accuracy, "patches_reached": touched,
                              "patches": n_patches, "painted_patches": 1}
    print(json.dumps(report, indent=2))
    print(f"\nPainted 1 of {n_patches} red patches; the edit reached {touched} of them; "
          f"per-sample accuracy against the ground truth {accuracy:.3f}.")
    print(f"Files: {out / 'patches.npz'} -> {out / 'patches_edited.npz'}")
    return 0 if accuracy >= 0.98 else 1
