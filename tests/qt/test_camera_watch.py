"""CameraWatch: one redraw per burst of camera moves, none after release."""

from __future__ import annotations

import vtk
from PyQt6.QtCore import QObject


def test_a_burst_of_moves_redraws_once_and_a_released_camera_not_at_all(qtbot):
    from appedit_viz.qt.analysis.camera_watch import CameraWatch

    redraws: list[int] = []
    owner = QObject()
    watch = CameraWatch(lambda: redraws.append(1), owner)
    first, second = vtk.vtkCamera(), vtk.vtkCamera()
    watch.watch(first)
    for _ in range(3):  # one drag: several modified events before the loop turns
        first.Azimuth(5.0)
    qtbot.waitUntil(lambda: len(redraws) == 1, timeout=1000)
    qtbot.wait(20)
    assert len(redraws) == 1
    watch.watch(second)  # the first camera is released
    first.Azimuth(5.0)
    qtbot.wait(20)
    assert len(redraws) == 1
    second.Elevation(5.0)
    qtbot.waitUntil(lambda: len(redraws) == 2, timeout=1000)
    watch.watch(None)
    second.Elevation(5.0)
    qtbot.wait(20)
    assert len(redraws) == 2
    assert first.HasObserver("ModifiedEvent") == 0 and second.HasObserver("ModifiedEvent") == 0
