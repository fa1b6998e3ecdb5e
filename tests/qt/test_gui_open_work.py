"""Opening a file leaves the GUI thread little to do: the worker that reads the file also
tries the edit operations and loads the compiled shading, and binding draws each view
once, after the binding, instead of a synchronous frame per actor and camera change."""

from __future__ import annotations

import threading

import numpy as np
from guihelpers import close_window, grab, new_window, open_in_window, view_part
from pyvistaqt import QtInteractor

from appedit_viz.core.interchange import write_npz
from appedit_viz.model import editschema
from appedit_viz.model.session import open_source


def _ward_file(tmp_path, seed: int):
    from appedit_builtins.demos.patches import make_patches

    path = tmp_path / f"patches{seed}.npz"
    write_npz(path, make_patches(size=48, seed=seed, count=6))
    return path


def test_binding_a_document_draws_each_view_once_after_it(qtbot, tmp_path):
    win = new_window(qtbot, tmp_path)
    win.set_document(open_source(str(_ward_file(tmp_path, 1))))
    win.show()
    qtbot.waitExposed(win)
    qtbot.waitUntil(win.idle, timeout=60000)
    before = view_part(win, grab(win)).astype(int)
    plotters = [p for p in win.findChildren(QtInteractor) if p.isVisible()]
    frames = [0] * len(plotters)

    def counter(k: int):
        return lambda *_args: frames.__setitem__(k, frames[k] + 1)

    tags = [(p, p.render_window.AddObserver("EndEvent", counter(k)))
            for k, p in enumerate(plotters)]
    doc = open_source(str(_ward_file(tmp_path, 2)))
    win.set_document(doc)
    assert sum(frames) == 0  # nothing drawn while the panels and views rebuild
    assert not any(p.suppress_rendering for p in plotters)
    qtbot.waitUntil(lambda: all(frames) and win.idle(), timeout=60000)
    after = view_part(win, grab(win)).astype(int)
    # the new material is on screen: a different texture of patches
    assert np.abs(after - before).mean() > 1.0
    for p, tag in tags:
        p.render_window.RemoveObserver(tag)
    close_window(win)


def test_a_background_open_does_the_first_uses_in_its_worker(qtbot, tmp_path, monkeypatch):
    from appedit_builtins.brdf import ward

    threads: dict[str, list[str]] = {"schema": [], "shading": []}
    schema_of, shade = editschema._group_schema, ward.WardModel.srgb8_rows

    def recorded_schema(*args):
        threads["schema"].append(threading.current_thread().name)
        return schema_of(*args)

    def recorded_shading(self, *args):
        threads["shading"].append(threading.current_thread().name)
        return shade(self, *args)

    monkeypatch.setattr(editschema, "_SCHEMAS", {})
    monkeypatch.setattr(editschema, "_group_schema", recorded_schema)
    monkeypatch.setattr(ward.WardModel, "srgb8_rows", recorded_shading)
    win = open_in_window(qtbot, tmp_path, _ward_file(tmp_path, 3))
    main = threading.main_thread().name
    assert threads["schema"] and main not in threads["schema"]
    # the first shading ran in the worker; the window's own shading came after it
    assert threads["shading"] and threads["shading"][0] != main
    close_window(win)
