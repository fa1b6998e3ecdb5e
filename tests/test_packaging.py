"""Every package folder is installed (the list in pyproject.toml is explicit)."""

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed_in_pyproject():
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = {
        ".".join(p.parent.relative_to(REPO).parts)
        for p in (REPO / "appedit_viz").rglob("__init__.py")
    }
    builtins = REPO / "plugins"
    found |= {
        ".".join(p.parent.relative_to(builtins).parts)
        for p in (builtins / "appedit_builtins").rglob("__init__.py")
    }
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"
    assert config["package-dir"]["appedit_builtins"] == "plugins/appedit_builtins"


def test_the_benchmark_is_not_installed_with_the_application():
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert (REPO / "benchmarks" / "__main__.py").is_file()
    assert not any(p.split(".")[0] == "benchmarks" for p in config["packages"])
