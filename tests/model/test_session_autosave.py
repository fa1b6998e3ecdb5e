"""Sessions round-trip (same influences after reopening); autosave survives a kill."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from modelhelpers import paint

from appedit_viz.core.errors import InputError
from appedit_viz.core.interchange import write_npz
from appedit_viz.model.autosave import Autosave
from appedit_viz.model.session import load_session, open_source, save_session


@pytest.fixture
def material(tmp_path, patches):
    path = tmp_path / "patches.npz"
    write_npz(path, patches)
    return path


def solved(doc):
    req = doc.solve_request()
    values = doc.propagator.influence(req.constraints).values
    doc.set_influence(req.cids, values, req.revision)
    return doc.influence_matrix()


def edited_doc(material):
    doc = open_source(str(material))
    labels = doc.dataset.extras["labels"]
    doc.add_constraint("red", {"kd": {"scale": [0.3, 1.0, 2.0]}, "alpha": {"scale": 0.5}})
    paint(doc, np.flatnonzero(labels == 1)[:12])
    doc.add_constraint("keep")
    paint(doc, np.flatnonzero(labels == 0)[:12])
    doc.rename_constraint(doc.constraints[1].cid, "background")
    doc.set_light([0.0, 0.5, 1.0])
    return doc


def test_session_round_trip_reproduces_influences(tmp_path, material):
    doc = edited_doc(material)
    inf = solved(doc)
    path = tmp_path / "s.json"
    save_session(path, doc, {"camera": {"position": [1, 2, 3]}})
    again, view = load_session(path)
    assert view == {"camera": {"position": [1, 2, 3]}}
    assert [c.name for c in again.constraints] == ["red", "background"]
    assert [c.edits for c in again.constraints] == [c.edits for c in doc.constraints]
    for a, b in zip(again.constraints, doc.constraints, strict=True):
        np.testing.assert_array_equal(a.samples, b.samples)
        assert a.colour == b.colour
    np.testing.assert_allclose(again.light, doc.light)
    np.testing.assert_allclose(solved(again), inf, atol=1e-6)
    np.testing.assert_allclose(again.edited_params(), doc.edited_params(), atol=1e-6)
    assert len(again.undo) == 0
    assert json.loads(path.read_text())["version"] == 1


def test_session_keeps_graph_settings(tmp_path, material):
    from appedit_viz.core.graph import GraphSettings
    from appedit_viz.core.propagation import PropagationSettings
    from appedit_viz.model.session import to_dict

    doc = open_source(str(material), PropagationSettings(graph=GraphSettings(neighbors=7,
                                                                             alpha=0.25)))
    d = to_dict(doc)
    assert d["graph"]["neighbors"] == 7 and d["graph"]["alpha"] == 0.25
    path = tmp_path / "g.json"
    save_session(path, doc)
    again, _ = load_session(path)
    assert again.propagator.settings.graph == doc.propagator.settings.graph


def test_version_0_session_is_migrated(tmp_path, material):
    path = tmp_path / "old.json"
    path.write_text(json.dumps({
        "format": "appedit-viz-session", "version": 0, "dataset": material.name,
        "strokes": {"red": [1, 2, 3]}, "edits": {"red": {"kd": {"scale": 0.5}}},
    }))
    doc, _ = load_session(path)
    assert doc.constraints[0].name == "red"
    assert doc.constraints[0].samples.tolist() == [1, 2, 3]
    assert doc.constraints[0].edits == {"kd": {"scale": 0.5}}


@pytest.mark.parametrize("content, problem", [
    ("{", "not a readable JSON session"),
    ('{"format": "x"}', "not an appedit-viz session"),
    ('{"format": "appedit-viz-session", "version": 99, "dataset": "a"}', "newer"),
    ('{"format": "appedit-viz-session", "version": 1}', "names no dataset"),
])
def test_bad_sessions_give_one_line_errors(tmp_path, content, problem):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputError) as err:
        load_session(path)
    assert str(err.value).startswith(str(path)) and problem in str(err.value)
    assert "\n" not in str(err.value)


def test_session_with_out_of_range_samples_is_refused(tmp_path, material):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"format": "appedit-viz-session", "version": 1,
                                "dataset": str(material),
                                "constraints": [{"name": "a", "samples": [10**6]}]}))
    with pytest.raises(InputError, match="outside"):
        load_session(path)


def test_killed_process_leaves_a_recoverable_autosave(tmp_path, material):
    """A child writes its autosave and is killed; the next 'start' finds and loads it."""
    folder = tmp_path / "autosave"
    script = textwrap.dedent(f"""
        import os, signal, numpy as np
        from appedit_viz.model.autosave import Autosave
        from appedit_viz.model.session import open_source
        doc = open_source({str(material)!r})
        doc.add_constraint("crash", {{"kd": {{"scale": 0.5}}}})
        doc.begin_stroke(); doc.stroke_paint(np.arange(7)); doc.end_stroke()
        Autosave({str(folder)!r}).write(doc)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -9, err.decode()
    me = Autosave(folder)
    orphans = me.orphans()
    assert len(orphans) == 1 and orphans[0].name == f"autosave-{proc.pid}.json"
    doc, _ = load_session(orphans[0])
    assert doc.constraints[0].name == "crash" and doc.constraints[0].samples.tolist() == list(
        range(7))


def test_clean_exit_and_live_processes_leave_nothing_to_recover(tmp_path, doc, material):
    folder = tmp_path / "a"
    live = Autosave(folder, pid=os.getppid())  # a running process: not an orphan
    d = open_source(str(material))
    live.write(d)
    me = Autosave(folder)
    me.write(d)
    assert me.orphans() == []
    me.discard()
    assert not me.path.exists()
    Autosave(folder).write(doc)  # demo source without a file: still a session
