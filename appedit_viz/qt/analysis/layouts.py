"""Named window layouts: which docks show where, plus per-view settings.

A layout file (``layouts/NAME.json``) is::

    {"format": "appedit-viz-layout", "version": 2, "name": "graph-analysis",
     "docks": {"graphDock": {"visible": true, "area": "left"}, ...},
     "tabs": [["graphDock", "inspectionDock"]],
     "splits": [["timeDock", "embeddingDock", "vertical"]],
     "views": {"influence": {"colormap": "magma", "camera_link": true}, ...}}

``docks`` places and shows/hides docks by object name (missing docks keep
their place), ``tabs`` stacks docks, ``splits`` puts the second dock beside
(horizontal) or below (vertical) the first, ``views`` is merged into the analysis
parameters (analysis/params.py). A window's exact ``saveState`` may be kept
in ``dock_state`` (version 1 files, as the main window saves them, have only
that). The last applied layout is remembered in QSettings and restored on start.
"""

from __future__ import annotations

import base64
import json
from importlib import resources
from pathlib import Path

from PyQt6.QtCore import QByteArray, Qt
from PyQt6.QtGui import QAction, QActionGroup
from PyQt6.QtWidgets import QDockWidget, QMainWindow

from appedit_viz.core.atomic import write_text_atomic
from appedit_viz.core.errors import InputError
from appedit_viz.core.jsonfile import read_json
from appedit_viz.qt.analysis.docks import analysis_context

SHIPPED = "appedit_viz.layouts"  # package data: the top-level layouts/ folder
DEFAULT_LAYOUT = "painting"
SETTINGS_KEY = "analysis/lastLayout"
FORMAT = "appedit-viz-layout"
Area = Qt.DockWidgetArea
AREAS = {"left": Area.LeftDockWidgetArea, "right": Area.RightDockWidgetArea,
         "top": Area.TopDockWidgetArea, "bottom": Area.BottomDockWidgetArea}
KEYS = {"format", "version", "name", "description", "docks", "tabs", "splits", "views",
        "dock_state"}
ORIENTATIONS = {"horizontal": Qt.Orientation.Horizontal, "vertical": Qt.Orientation.Vertical}


def layout_names() -> list[str]:
    """The shipped layouts, read through ``importlib.resources`` (so a wheel has them)."""
    return sorted(e.name.removesuffix(".json") for e in resources.files(SHIPPED).iterdir()
                  if e.name.endswith(".json"))


def layout_path(name_or_path: str | Path) -> Path:
    """A layout file the user named, else the shipped layout of that name."""
    p = Path(name_or_path)
    if p.suffix == ".json" or p.exists():
        return p
    with resources.as_file(resources.files(SHIPPED) / f"{name_or_path}.json") as shipped:
        return shipped  # installed packages are plain folders: the path outlives the block


def read_layout(name_or_path: str | Path) -> dict:
    """The checked layout dict; InputError naming the file on any problem."""
    p = layout_path(name_or_path)
    data = read_json(p, "not a readable JSON layout",
                     missing="no such layout (a file, or a name in layouts/)")
    try:
        _check(data)
    except InputError as err:
        raise err.with_path(p) from None
    return data


def _check(data) -> None:
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(f"not a layout file (missing \"format\": \"{FORMAT}\")")
    unknown = sorted(set(data) - KEYS)
    if unknown:
        raise InputError(f"unknown layout key(s) {', '.join(unknown)}")
    for name, spec in data.get("docks", {}).items():
        if not isinstance(spec, dict) or set(spec) - {"visible", "area", "size"}:
            raise InputError(f"dock '{name}' must be {{visible, area, size}}")
        if "area" in spec and spec["area"] not in AREAS:
            raise InputError(f"dock '{name}': area must be one of {', '.join(AREAS)}")
    tabs = data.get("tabs", [])
    if not isinstance(tabs, list) or not all(isinstance(t, list) for t in tabs):
        raise InputError("'tabs' must be a list of lists of dock names")
    for split in data.get("splits", []):
        if not (isinstance(split, list) and len(split) == 3 and split[2] in ORIENTATIONS):
            raise InputError("each split must be [first dock, second dock, "
                             "\"horizontal\" or \"vertical\"]")


def docks_of(window: QMainWindow) -> dict[str, QDockWidget]:
    return {d.objectName(): d for d in window.findChildren(QDockWidget) if d.objectName()}


def apply_layout(window: QMainWindow, name_or_path: str | Path, remember: bool = True) -> dict:
    """Apply a layout to ``window``; returns it. Unknown dock names are an error."""
    data = read_layout(name_or_path)
    path = layout_path(name_or_path)
    docks = docks_of(window)
    named = [*data.get("docks", {}), *sum(data.get("tabs", []), []),
             *(n for s in data.get("splits", []) for n in s[:2])]
    missing = [n for n in named if n not in docks]
    if missing:
        raise InputError(f"no dock named {', '.join(sorted(set(missing)))} in this window", path)
    if "dock_state" in data:
        state = QByteArray(base64.b64decode(data["dock_state"]))
        if not window.restoreState(state):
            raise InputError("the saved dock state does not fit this window", path)
    _place_docks(window, docks, data)
    ctx = analysis_context(window)
    if ctx is not None and data.get("views"):
        try:
            ctx.apply_params(data["views"])
        except ValueError as err:
            raise InputError(f"views: {err}", path) from None
    if remember and hasattr(window, "settings"):
        window.settings.setValue(SETTINGS_KEY, str(name_or_path))
    return data


def _place_docks(window: QMainWindow, docks: dict[str, QDockWidget], data: dict) -> None:
    for name, spec in data.get("docks", {}).items():
        dock = docks[name]
        if "area" in spec:
            dock.setFloating(False)
            window.addDockWidget(AREAS[spec["area"]], dock)
        dock.setVisible(bool(spec.get("visible", True)))
    for first, second, orientation in data.get("splits", []):
        window.splitDockWidget(docks[first], docks[second], ORIENTATIONS[orientation])
    for group in data.get("tabs", []):
        for other in group[1:]:
            window.tabifyDockWidget(docks[group[0]], docks[other])
        if group:
            docks[group[0]].raise_()
    sized = [(docks[n], s["size"]) for n, s in data.get("docks", {}).items() if "size" in s]
    for orientation in (Qt.Orientation.Horizontal, Qt.Orientation.Vertical):
        pairs = [(d, int(sz[0 if orientation == Qt.Orientation.Horizontal else 1]))
                 for d, sz in sized if not d.isHidden()]
        if pairs:
            window.resizeDocks([d for d, _ in pairs], [s for _, s in pairs], orientation)


def layout_of(window: QMainWindow, name: str = "custom") -> dict:
    """The window's current layout as a (version 2) layout dict."""
    docks = {}
    for n, d in docks_of(window).items():
        area = window.dockWidgetArea(d)
        names = {v: k for k, v in AREAS.items()}
        spec = {"visible": not d.isHidden()}
        if area in names:
            spec["area"] = names[area]
        docks[n] = spec
    ctx = analysis_context(window)
    views = {}
    if ctx is not None:
        js = ctx.params.to_json()
        views = {k: js[k] for k in ("influence", "embedding", "time")}
    state = bytes(window.saveState().toBase64()).decode("ascii")
    return {"format": FORMAT, "version": 2, "name": name, "docks": docks, "views": views,
            "dock_state": state}


def save_layout(window: QMainWindow, path: str | Path, name: str | None = None) -> None:
    p = Path(path)
    write_text_atomic(p, json.dumps(layout_of(window, name or p.stem), indent=1) + "\n")


def reset_layout(window: QMainWindow) -> dict:
    return apply_layout(window, DEFAULT_LAYOUT)


def restore_last_layout(window: QMainWindow) -> str | None:
    """Re-apply the layout used last (QSettings); falls back to the default silently."""
    last = window.settings.value(SETTINGS_KEY) if hasattr(window, "settings") else None
    for candidate in (last, DEFAULT_LAYOUT):
        if not candidate:
            continue
        try:
            apply_layout(window, candidate)
            return str(candidate)
        except InputError:
            continue
    return None


def layout_menu_actions(window: QMainWindow) -> list[QAction]:
    """View-menu actions: one per layout in layouts/, "Reset Layout", a toggle per dock.

    Separators are QActions with ``isSeparator()``, so ``menu.addActions`` takes the list.
    """
    group = QActionGroup(window)
    actions: list[QAction] = []
    for name in layout_names():
        act = QAction(f"Layout: {name.replace('-', ' ')}", window)
        act.setObjectName(f"layout-{name}")
        act.setCheckable(True)
        act.setActionGroup(group)
        act.triggered.connect(lambda _=False, n=name: apply_layout(window, n))
        actions.append(act)
    reset = QAction("Reset Layout", window)
    reset.setObjectName("layout-reset")
    reset.triggered.connect(lambda _=False: reset_layout(window))
    actions += [_separator(window), reset, _separator(window)]
    for _name, dock in sorted(docks_of(window).items()):
        actions.append(dock.toggleViewAction())
    return actions


def _separator(window: QMainWindow) -> QAction:
    act = QAction(window)
    act.setSeparator(True)
    return act
