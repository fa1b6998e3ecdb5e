"""GUI fixtures: a main window on a small demo, fresh settings, no leftovers.

Runs under Xvfb (pytest-xvfb starts it); QtInteractor needs the xcb platform.
"""

from __future__ import annotations

import pytest

pytest.importorskip("pyvistaqt")


from guihelpers import bound_window, close_window  # noqa: E402

from appedit_viz.core.interchange import write_npz  # noqa: E402


@pytest.fixture
def material(tmp_path):
    from appedit_builtins.demos.patches import make_patches

    path = tmp_path / "patches.npz"
    write_npz(path, make_patches(size=64, seed=3, count=8))
    return path


@pytest.fixture
def window(qtbot, tmp_path, material):
    win = bound_window(qtbot, tmp_path, material)
    yield win
    close_window(win)
