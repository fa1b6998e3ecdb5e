"""A third-party plugin package, discovered through entry points and used end to end.

The example package in ``tests/third_party/appedit_phong`` is "installed" into a
temporary site folder the way pip lays it out (the package plus a
``*.dist-info`` with its entry points, generated from its pyproject.toml), so
discovery goes through ``importlib.metadata`` exactly as for a real install.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from appedit_viz.core.errors import InputError
from appedit_viz.plugins import Registry

EXAMPLE = Path(__file__).resolve().parents[1] / "third_party" / "appedit_phong"


def fake_install(site: Path, root: Path) -> None:
    """Lay out ``root``'s package and dist-info in ``site`` as pip would."""
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    shutil.copytree(root / "appedit_phong", site / "appedit_phong")
    info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    lines = []
    for group, entries in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{k} = {v}" for k, v in entries.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")


def broken_install(site: Path) -> None:
    info = site / "broken_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[appedit_viz.brdf]\nbroken = no_such_module:Model\n")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    site = tmp_path_factory.mktemp("site")
    fake_install(site, EXAMPLE)
    broken_install(site)
    return site


def run(site, *args):
    env = dict(os.environ, PYTHONPATH=str(site))
    cmd = [sys.executable, "-m", "appedit_viz.cli", "-q", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env)


def test_plugins_lists_the_third_party_package_and_isolates_a_broken_one(site):
    r = run(site, "plugins")
    assert r.returncode == 0, r.stderr
    rows = {line.split()[1]: line for line in r.stdout.splitlines()[1:]}
    assert "appedit-phong" in rows["blinn_phong"] and "0.1.0" in rows["blinn_phong"]
    assert "appedit-phong" in rows["samples_csv"]
    assert "FAILED" in rows["broken"] and "no_such_module" in rows["broken"]
    assert "FAILED" not in rows["ward"]


def phong_material(path: Path, patches):
    """The patches demo converted to Blinn-Phong (shininess from Ward's alpha)."""
    sys.path.insert(0, str(EXAMPLE))
    try:
        from appedit_phong.samples_csv import SamplesCsvFormat
    finally:
        sys.path.remove(str(EXAMPLE))
    alpha = patches.params[:, 6]
    shininess = np.clip(2.0 / alpha**2 - 2.0, 1.0, 1e4)
    params = np.column_stack([patches.params[:, :6], shininess])
    ds = patches.with_params(params)
    ds.model, ds.param_names = "blinn_phong", ("kd_r", "kd_g", "kd_b", "ks_r", "ks_g",
                                               "ks_b", "shininess")
    SamplesCsvFormat().write(path, ds)
    return SamplesCsvFormat


def test_propagate_reads_edits_and_writes_through_the_third_party_plugins(
        site, tmp_path, patches_small):
    src = tmp_path / "in.samples.csv"
    fmt = phong_material(src, patches_small)
    patch, labels = patches_small.extras["patch"], patches_small.extras["labels"]
    edits = {"constraints": [
        {"name": "paint", "samples": np.flatnonzero(patch == 0)[:10].tolist(),
         "edit": {"shininess": {"scale": 4.0}, "kd": {"scale": 0.5}}},
        {"name": "keep", "samples": np.flatnonzero(labels == 0)[::400].tolist()}]}
    (tmp_path / "edits.json").write_text(json.dumps(edits))
    out = tmp_path / "out.samples.csv"
    r = run(site, "propagate", src, "--edits", tmp_path / "edits.json", "--out", out)
    assert r.returncode == 0, r.stderr
    before, after = fmt().read(src), fmt().read(out)
    ratio = after.params[:, 6] / before.params[:, 6]
    assert np.median(ratio[labels == 1]) > 3.8
    np.testing.assert_allclose(np.median(ratio[labels == 0]), 1.0, atol=0.01)
    assert after.model == "blinn_phong"


def test_the_example_runs_the_conformance_kit_in_its_own_test_suite(site, tmp_path):
    """The example's tests, in a pytest session of their own (no conftest of ours):
    the kit's fixtures arrive through the ``pytest11`` entry point."""
    shutil.copytree(EXAMPLE / "tests", tmp_path / "tests")
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    env = dict(os.environ, PYTHONPATH=str(site))
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "-p", "no:xvfb", "tests"], capture_output=True, text=True, env=env,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 passed" in r.stdout


def test_a_plugin_that_fails_to_load_does_not_take_the_others_down():
    registry = Registry()
    registry.discover()
    registry._entries["brdf"]["broken"] = metadata.EntryPoint(
        name="broken", value="no_such_module:Model", group="appedit_viz.brdf")
    with pytest.raises(InputError, match="plugin 'broken' failed to load"):
        registry.get("brdf", "broken")
    assert registry.get("brdf", "ward")().name == "ward"
    assert ("brdf", "broken") in registry.load_errors
