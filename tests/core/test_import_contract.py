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


def test_the_command_line_builds_its_parser_without_numpy_or_plugins():
    """``appedit-viz gui`` reaches its splash, and ``--help`` its text, without the core:
    the parser's choices come from ``core.choices``; numpy, scipy, the kernels, VTK
    and the plugins are imported inside the commands that use them."""
    code = (
        "import sys\n"
        "from appedit_viz.cli import build_parser\n"
        "parser = build_parser()\n"
        "parser.format_help()\n"
        "args = parser.parse_args(['gui', 'material.npz'])\n"
        "assert args.input == 'material.npz'\n"
        "parser.parse_args(['propagate', 'a.npz', '--edits', 'e.json', '--out', 'b.npz',\n"
        "                   '--solver', 'jacobi', '--knn', 'exact', '--features', 'sqrt'])\n"
        "print(' '.join(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(out.stdout.split())
    heavy = {m for m in loaded if m.split(".")[0] in
             ("numpy", "scipy", "numba", "pynndescent", "PyQt6", *FORBIDDEN)}
    assert not heavy, sorted(heavy)
    assert "appedit_viz.plugins" not in loaded and "appedit_viz.core.propagation" not in loaded


def test_the_parser_offers_the_cores_own_choices():
    """The names the parser offers are the ones the core implements."""
    from appedit_viz.cli import build_parser
    from appedit_viz.core import features, knn, reduction, solvers
    from appedit_viz.core.solvers import pcg

    assert solvers.SOLVERS and solvers.DEFAULT_SOLVER in solvers.SOLVERS
    assert features.DEFAULT_TRANSFORM in features.TRANSFORMS
    assert "auto" in knn.BACKENDS and 0 < reduction.DEFAULT_TOLERANCE < reduction.MAX_TOLERANCE
    assert 0 < pcg.DEFAULT_TOL < 1
    args = build_parser().parse_args(["graph", "a.npz", "--knn", knn.BACKENDS[-1],
                                      "--features", features.TRANSFORMS[-1]])
    assert (args.knn, args.features) == (knn.BACKENDS[-1], features.TRANSFORMS[-1])
