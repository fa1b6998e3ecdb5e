"""The model never imports Qt or VTK; render's numpy part imports no Qt."""

from __future__ import annotations

import subprocess
import sys


def imported_after(modules: list[str]) -> set[str]:
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules)
            + "print(' '.join(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return {name.split(".")[0] for name in out.split()}


def test_model_imports_no_gui_or_rendering_library():
    mods = imported_after(["appedit_viz.model.document", "appedit_viz.model.session",
                           "appedit_viz.model.autosave", "appedit_viz.model.painting",
                           "appedit_viz.model.editschema", "appedit_viz.model.selection"])
    assert not mods & {"PyQt6", "vtk", "vtkmodules", "pyvista", "pyvistaqt"}


def test_render_imports_no_qt():
    mods = imported_after(["appedit_viz.render.shading", "appedit_viz.render.picking",
                           "appedit_viz.render.geometry", "appedit_viz.render.actors"])
    assert "PyQt6" not in mods and "pyvistaqt" not in mods
