"""The analysis Logic runs without a GUI: importing and using it loads no Qt or VTK."""

from __future__ import annotations

import subprocess
import sys

CODE = """
import sys, numpy as np
import appedit_viz.analysis.embedding, appedit_viz.analysis.graph_tools
import appedit_viz.analysis.influence as inf, appedit_viz.analysis.params
import appedit_viz.analysis.selecting, appedit_viz.analysis.timeline
import appedit_viz.analysis.inspection
inf.map_scalars(np.linspace(0, 1, 5), 0, 1, "viridis")
inf.categorical_colours(np.arange(3))
bad = sorted(m for m in sys.modules if m.split(".")[0] in
             ("PyQt6", "vtk", "vtkmodules", "pyvista", "pyvistaqt") or m == "matplotlib.pyplot")
print(",".join(bad))
"""


def test_analysis_logic_imports_no_gui_or_rendering_library():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "", out.stdout
