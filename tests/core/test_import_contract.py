"""The core imports no GUI or rendering library (napari-style layer contract)."""

import subprocess
import sys

FORBIDDEN = ("PyQt6", "vtk", "vtkmodules", "pyvista", "pyvistaqt")


def test_core_and_cli_import_without_qt_or_vtk():
    code = (
        "import sys, pkgutil, importlib, appedit_viz.core as c\n"
        "for m in pkgutil.walk_packages(c.__path__, 'appedit_viz.core.'):\n"
        "    importlib.import_module(m.name)\n"
        "import appedit_viz.cli, appedit_viz.materials, appedit_builtins.brdf.ward\n"
        "print(' '.join(sorted(m.split('.')[0] for m in sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(out.stdout.split())
    assert "appedit_viz" in loaded
    assert not loaded & set(FORBIDDEN), loaded & set(FORBIDDEN)


def test_import_linter_contract_holds():
    import shutil

    lint = shutil.which("lint-imports", path=str(__import__("pathlib").Path(sys.executable).parent))
    assert lint, "import-linter is part of the test extras"
    out = subprocess.run([lint], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
