"""pytest plugin of the conformance kit (the ``pytest11`` entry point ``appedit_viz``).

Loaded by pytest wherever appedit-viz is installed, so it stays cheap: the
registry is read only when a test asks for ``installed_brdf_model``.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest


@pytest.fixture
def conformance_rng(request) -> np.random.Generator:
    """A generator seeded from the test's name: reruns draw the same numbers."""
    return np.random.default_rng(zlib.crc32(request.node.name.encode()))


@pytest.fixture
def installed_brdf_model(request):
    """An instance of one installed BRDF model; a test using it runs once per model."""
    from appedit_viz.plugins import brdf_model

    return brdf_model(request.param)


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "installed_brdf_model" in metafunc.fixturenames:
        from appedit_viz.plugins import REGISTRY

        names = REGISTRY.names("brdf")
        metafunc.parametrize("installed_brdf_model", names, ids=names, indirect=True)
