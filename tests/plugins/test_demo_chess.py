"""The chess demo: ground truth, validity, and recovery by propagation."""

import numpy as np
import pytest

from appedit_builtins.brdf.radial_profile import RadialProfileModel
from appedit_builtins.demos.chess import make_chess
from appedit_viz.core.edits import Constraint
from appedit_viz.core.propagation import Propagator

MODEL = RadialProfileModel()


@pytest.fixture(scope="module")
def chess():
    return make_chess(size=64, seed=1)


def test_layout_and_validity(chess):
    labels = chess.extras["labels"]
    assert chess.n_samples == 64 * 64 and chess.grid_shape == (64, 64)
    assert MODEL.check_params(chess.params) is None
    assert MODEL.total(chess.params).max() <= 1.0
    counts = np.bincount(labels, minlength=4)
    # 32 + 32 squares of 8 x 8 texels; 16 pieces of each colour of ~ pi (0.32 * 8)^2 texels
    assert counts[2] == counts[3] and 16 * 15 < counts[2] < 16 * 26
    assert counts[0] + counts[1] + counts[2] + counts[3] == 4096
    grid = labels.reshape(64, 64)
    assert grid[0, 0] == 0 and grid[0, 8] == 1 and grid[4, 4] == 2 and grid[60, 60] == 3
    assert grid[28, 28] == 0 and grid[28, 36] == 1  # middle rows carry no pieces


def test_seeded(chess):
    again = make_chess(size=64, seed=1)
    np.testing.assert_array_equal(again.params, chess.params)
    assert not np.array_equal(make_chess(size=64, seed=2).params, chess.params)


def test_propagation_from_a_few_strokes_recovers_the_labels(chess):
    labels = chess.extras["labels"]
    rng = np.random.default_rng(0)
    constraints = [
        Constraint(f"label{k}", rng.choice(np.flatnonzero(labels == k), 3, replace=False))
        for k in range(4)
    ]
    influence = Propagator(chess, MODEL).influence(constraints)
    predicted = np.argmax(influence.values, axis=0)
    accuracy = float(np.mean(predicted == labels))
    assert accuracy >= 0.95, accuracy
