"""What the wheel ships: every package, the package data, every imported dependency."""

from __future__ import annotations

import ast
import importlib.util
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((REPO / "pyproject.toml").read_text())
SETUPTOOLS = CONFIG["tool"]["setuptools"]


def package_folders() -> dict[str, Path]:
    """Import name -> folder of every package in the source tree, as setuptools maps them."""
    found = {}
    roots = {"appedit_viz": REPO / "appedit_viz", **{
        name: REPO / folder for name, folder in SETUPTOOLS["package-dir"].items()}}
    for name, folder in roots.items():
        for init in folder.rglob("__init__.py"):
            rel = init.parent.relative_to(folder).parts
            if not any(part.startswith(("_", ".")) for part in rel):
                found[".".join((name, *rel))] = init.parent
    return found


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(SETUPTOOLS["packages"])
    found = set(package_folders())
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"
    assert SETUPTOOLS["package-dir"]["appedit_builtins"] == "plugins/appedit_builtins"
    assert SETUPTOOLS["package-dir"]["appedit_viz.layouts"] == "layouts"


def test_the_benchmark_is_not_installed_with_the_application():
    assert (REPO / "benchmarks" / "__main__.py").is_file()
    assert not any(p.split(".")[0] == "benchmarks" for p in SETUPTOOLS["packages"])


def third_party_imports() -> dict[str, str]:
    """Top-level name -> one file importing it, over the application and the plugins."""
    local = {"appedit_viz", "appedit_builtins"}
    names: dict[str, str] = {}
    for root in ("appedit_viz", "plugins"):
        for path in (REPO / root).rglob("*.py"):
            if path.name == "pytest_plugin.py":
                continue  # runs only inside the pytest that loads it: pytest is not a dependency
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    modules = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    modules = [node.module]
                else:
                    continue
                for module in modules:
                    top = module.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in local:
                        names.setdefault(top, str(path.relative_to(REPO)))
    return names


def providers(module: str, table: dict[str, list[str]]) -> set[str]:
    """Distributions installing top-level ``module`` (extension modules by their file)."""
    if module in table:
        return set(table[module])
    spec = importlib.util.find_spec(module)
    origin = Path(spec.origin).name if spec and spec.origin else None
    return {d.metadata["Name"] for d in metadata.distributions()
            if origin and any(str(f) == origin for f in d.files or ())}


def normalise(requirement: str) -> str:
    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_every_imported_module_is_a_declared_dependency():
    project = CONFIG["project"]
    runtime = {normalise(r) for r in project["dependencies"]}
    gui = {normalise(r) for r in project["optional-dependencies"]["gui"]}
    test_only = {normalise(r) for r in project["optional-dependencies"]["test"]}
    table = metadata.packages_distributions()
    imports = third_party_imports()
    assert "numba" in imports and "numpy" in imports  # the scan sees the hot path
    for module, where in imports.items():
        dists = {normalise(d) for d in providers(module, table)}
        assert dists, f"{module} (imported in {where}) is not installed"
        assert dists & (runtime | gui), f"declare {sorted(dists)} ({module}, in {where})"
        assert not dists & (test_only - runtime - gui), f"{module} is test-only ({where})"


def test_testing_kit_imports_pytest_only_in_its_plugin():
    for path in (REPO / "appedit_viz").rglob("*.py"):
        if path.name != "pytest_plugin.py":
            assert "import pytest" not in path.read_text(encoding="utf-8"), path


def clean_copy(target: Path) -> Path:
    """The files git tracks (or would), as a fresh clone has them: no stale build/ folder."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            cwd=REPO, capture_output=True, check=True).stdout.split(b"\0")
    for name in filter(None, (n.decode() for n in listed)):
        if (REPO / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, target / name)
    return target


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    source = clean_copy(tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("dist")
    cmd = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(source)]
    subprocess.run(cmd, check=True, capture_output=True)
    (path,) = out.glob("appedit_viz-*.whl")
    return zipfile.ZipFile(path)


@pytest.mark.slow
def test_the_wheel_ships_layouts_demo_data_the_kit_and_its_pytest_plugin(wheel):
    names = set(wheel.namelist())
    layouts = {p.name for p in (REPO / "layouts").glob("*.json")}
    assert {n.rsplit("/", 1)[1] for n in names if n.startswith("appedit_viz/layouts/")
            and n.endswith(".json")} == layouts
    for data in ("spot.obj", "merl_lafortune_fits.csv", "README.md"):
        assert f"appedit_builtins/demos/data/{data}" in names
    assert "appedit_viz/testing/pytest_plugin.py" in names
    (entry_points,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
    text = wheel.read(entry_points).decode()
    assert "[pytest11]\nappedit_viz = appedit_viz.testing.pytest_plugin" in text
    assert not [n for n in names if n.startswith(("tests/", "benchmarks/"))]
