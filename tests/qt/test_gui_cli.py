"""``appedit-viz gui FILE --session S --screenshot OUT.png`` opens, renders, grabs, exits 0."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.gui


def make_session(path, material_path):
    from appedit_viz.model.session import open_source, save_session

    doc = open_source(str(material_path))
    patch = doc.dataset.extras["patch"]
    doc.add_constraint("paint", {"kd": {"scale": [0.2, 1.0, 3.0]}})
    doc.begin_stroke()
    doc.stroke_paint(np.flatnonzero(patch == 0))
    doc.end_stroke()
    doc.add_constraint("keep")
    doc.begin_stroke()
    doc.stroke_paint(np.flatnonzero(patch == -1)[:50])
    doc.end_stroke()
    save_session(path, doc)
    return doc


def run_cli(*args, tmp_path):
    env = dict(os.environ, APPEDIT_VIZ_AUTOSAVE_DIR=str(tmp_path / "autosave"),
               XDG_CONFIG_HOME=str(tmp_path / "config"))
    return subprocess.run([sys.executable, "-m", "appedit_viz.cli", *args], env=env,
                          capture_output=True, text=True, timeout=240)


def read_png(path):
    import imageio.v3 as iio

    return iio.imread(path)


def test_screenshot_of_a_session_shows_the_edit(tmp_path, material):
    session = tmp_path / "s.json"
    make_session(session, material)
    out = tmp_path / "shot.png"
    plain = tmp_path / "plain.png"
    proc = run_cli("gui", str(material), "--screenshot", str(plain), tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("gui", "--session", str(session), "--screenshot", str(out), tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr
    a, b = read_png(plain), read_png(out)
    assert a.shape == b.shape and a.shape[0] >= 600 and a.shape[1] >= 1000
    assert a[..., :3].std() > 10  # not a blank or black window
    # the edit turns red paint blue: the edited shot has far more blue-dominant pixels
    blue = lambda im: int(np.sum(im[..., 2].astype(int) - im[..., 0] > 60))  # noqa: E731
    assert blue(b) > blue(a) + 5000
    assert not list((tmp_path / "autosave").glob("*.json"))  # clean exit


def test_bad_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    proc = run_cli("gui", str(bad), "--screenshot", str(tmp_path / "x.png"), tmp_path=tmp_path)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0]


@pytest.mark.parametrize("layout", ["painting", "graph-analysis", "time-varying"])
def test_every_named_layout_opens_from_the_command_line(tmp_path, layout):
    """--layout on a time-varying material: the docks of the layout are in the picture."""
    from appedit_builtins.demos.steel import make_steel
    from appedit_viz.core.interchange import write_npz

    material = tmp_path / "steel.npz"
    write_npz(material, make_steel(size=24, frames=4))
    out = tmp_path / f"{layout}.png"
    proc = run_cli("gui", str(material), "--layout", layout, "--screenshot", str(out),
                   tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr
    img = read_png(out)
    assert img.shape[0] > 500 and img[..., :3].std() > 10  # a real picture, not blank


def test_a_window_is_shown_before_the_3d_modules_load(tmp_path, material):
    """The splash comes up before VTK is imported; the main window follows with the file."""
    env = dict(os.environ, APPEDIT_VIZ_AUTOSAVE_DIR=str(tmp_path / "autosave"),
               XDG_CONFIG_HOME=str(tmp_path / "config"), APPEDIT_VIZ_REPORT_SHOWN="1")
    proc = subprocess.run([sys.executable, "-m", "appedit_viz.cli", "gui", str(material),
                           "--screenshot", str(tmp_path / "x.png")], env=env,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    shown = [ln for ln in proc.stderr.splitlines() if ln.startswith("APPEDIT_VIZ_REPORT_SHOWN")]
    assert len(shown) == 1 and shown[0].endswith("numpy_loaded=0 vtk_loaded=0")
