"""Docks and controls: reachable edits in every layout, fine sliders, the light's limits."""

from __future__ import annotations

import numpy as np
import pytest
from guihelpers import grab, stroke, view_part
from PyQt6.QtCore import QPoint, Qt
from PyQt6.QtTest import QTest

from appedit_viz.qt.analysis import layouts
from appedit_viz.qt.model_view import MIN_ELEVATION
from appedit_viz.qt.panels import CENTRE, SCALE_STEPS

pytestmark = pytest.mark.gui


@pytest.mark.parametrize("name", layouts.layout_names())
def test_every_layout_keeps_the_edit_controls_reachable_and_views_readable(qtbot, window,
                                                                            name):
    window.apply_layout(name)
    qtbot.wait(50)
    docks = layouts.docks_of(window)
    edit = docks["editDock"]
    assert not edit.isHidden()
    if not window.tabifiedDockWidgets(edit):  # else one click on its tab shows it
        slider = next(iter(window.edit_panel.sliders.values()))
        assert not slider.visibleRegion().isEmpty()
    influence = docks["influenceDock"]
    if influence.isVisible():
        w = influence.widget().plotter.interactor
        assert w.width() >= 220 and w.height() >= 160
    inspection = docks["inspectionDock"]
    if inspection.isVisible():
        assert inspection.widget().table.height() >= 110


def test_edit_slider_is_fine_and_takes_a_typed_factor(qtbot, window):
    doc = window.doc
    doc.add_constraint()
    slider = window.edit_panel.sliders[("kd", "lightness")]
    typed = window.edit_panel.typed[("kd", "lightness")]
    window.edit_panel.parentWidget().parentWidget().ensureWidgetVisible(slider)
    qtbot.wait(20)
    # a real 50 px drag of the handle: less than a doubling
    from PyQt6.QtWidgets import QStyle, QStyleOptionSlider

    opt = QStyleOptionSlider()
    slider.initStyleOption(opt)
    handle = slider.style().subControlRect(QStyle.ComplexControl.CC_Slider, opt,
                                           QStyle.SubControl.SC_SliderHandle, slider).center()
    qtbot.mousePress(slider, Qt.MouseButton.LeftButton, pos=handle)
    for dx in range(5, 55, 5):
        QTest.mouseMove(slider, handle + QPoint(dx, 0))
    qtbot.mouseRelease(slider, Qt.MouseButton.LeftButton, pos=handle + QPoint(50, 0))
    factor = doc.active_constraint.edits["kd"]["lightness"]
    factor = float(np.mean(factor))
    assert 1.05 < factor < 2.0
    assert typed.value() == pytest.approx(factor, abs=1e-3)
    # one arrow key: a fine step of 1 / SCALE_STEPS of a doubling
    slider.setFocus()
    before = slider.value()
    qtbot.keyClick(slider, Qt.Key.Key_Right)
    assert slider.value() == before + 1
    assert 2 ** (1 / SCALE_STEPS) < 1.01
    # a typed value is taken as it is, and the slider follows
    typed.setValue(2.3)
    assert float(np.mean(doc.active_constraint.edits["kd"]["lightness"])) == pytest.approx(2.3)
    assert slider.value() == round(CENTRE + SCALE_STEPS * np.log2(2.3))
    typed.setValue(20.0)  # beyond the slider's range: the slider pins at its end
    assert float(np.mean(doc.active_constraint.edits["kd"]["lightness"])) == pytest.approx(20.0)
    assert slider.value() == slider.maximum()


def test_shift_drag_cannot_take_the_light_below_the_surface(qtbot, window):
    view = window.view
    disp = view._projection()[:, :2]
    centre = disp.mean(axis=0)
    dot0 = tuple(view.gizmo.dot.GetCenter())
    for direction in (-1, 1):  # tip it down, then up, 200 px and more each way
        path = [centre + [0, direction * k * 20] for k in range(16)]
        stroke(qtbot, window, path, modifier=Qt.KeyboardModifier.ShiftModifier)
        light = window.doc.light
        elevation = np.arcsin(np.dot(light, view.light_axis()))
        assert elevation >= MIN_ELEVATION - 1e-9
        img = view_part(window, grab(window))
        assert img.mean() > 25  # lit, not a black image
    assert tuple(view.gizmo.dot.GetCenter()) != dot0  # the gizmo shows where it went
    assert window.doc.constraints == []


def test_long_status_text_is_elided_with_the_full_text_in_the_tooltip(qtbot, window):
    long = "graph ready: " + "a hint that runs on and on " * 30
    window.show_status(long)
    label = window.status_label
    assert label.text() != long and label.text().endswith("\u2026")
    assert label.toolTip() == long
    assert label.fontMetrics().horizontalAdvance(label.text()) <= label.width()
    window.show_status("short")
    assert label.text() == "short" and label.toolTip() == ""
