"""Small documents for the model tests (no Qt)."""

from __future__ import annotations

import pytest

from appedit_viz.model.document import Document
from appedit_viz.plugins import brdf_model, demo_generator


@pytest.fixture
def patches():
    """A 32x32 patches demo: two materials, ground truth in extras."""
    return demo_generator("patches")(size=32, count=4)


@pytest.fixture
def doc(patches):
    return Document(patches, brdf_model("ward", patches.param_names), source="demo:patches")
