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
    assert again.graph_settings == doc.graph_settings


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


@pytest.mark.parametrize("old, current", [("amg", "multigrid"), ("cg", "jacobi")])
def test_a_session_with_an_old_solver_name_loads_with_the_current_name(
        tmp_path, material, old, current):
    """Sessions written before the solver names were settled keep "amg" or "cg" in the
    analysis tools' state; they load, and the names read as today's solvers."""
    from appedit_viz.analysis.params import AnalysisParams

    path = tmp_path / "old.json"
    path.write_text(json.dumps({
        "format": "appedit-viz-session", "version": 1, "dataset": material.name,
        "constraints": [{"name": "red", "samples": [1, 2, 3], "edits": {}}],
        "view": {"analysis": {"graph": {"alpha": 0.0, "neighbors": 10,
                                        "transfer": "gaussian", "solver": old}}},
    }))
    doc, view = load_session(path)
    assert doc.constraints[0].samples.tolist() == [1, 2, 3]
    assert AnalysisParams.from_json(view["analysis"]).graph.solver == current
    with pytest.raises(ValueError, match="^unknown solver 'gauss' \\(choose multigrid"):
        AnalysisParams.from_json({"graph": {"solver": "gauss"}})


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


def test_a_background_autosave_holds_the_document_as_it_was_when_asked(tmp_path, material):
    """The writer thread encodes a copy: paint and edits made after the call stay out."""
    d = open_source(str(material))
    d.add_constraint("early", {"kd": {"scale": 0.5}})
    d.begin_stroke()
    d.stroke_paint(np.arange(5))
    d.end_stroke()
    saver = Autosave(tmp_path / "bg")
    saver.write(d, wait=False)
    d.begin_stroke()
    d.stroke_paint(np.arange(5, 50))
    d.end_stroke()
    d.set_edit(d.constraints[0].cid, "kd", "scale", 3.0)
    saver.flush()
    assert saver.failure() is None
    back, _ = load_session(saver.path)
    assert back.constraints[0].samples.tolist() == list(range(5))
    assert back.constraints[0].edits == {"kd": {"scale": 0.5}}


def test_a_failed_background_autosave_is_reported(tmp_path, material):
    d = open_source(str(material))
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    saver = Autosave(blocker)  # its folder is a file: the write fails on the thread
    saver.write(d, wait=False)
    saver.flush()
    assert isinstance(saver.failure(), OSError | InputError)
    with pytest.raises((OSError, InputError)):
        saver.write(d)


# -- every field of a session is checked (issue 4) ------------------------------------------

def good_session(material) -> dict:
    return {"format": "appedit-viz-session", "version": 1, "dataset": str(material),
            "n_samples": 1024, "graph": {"neighbors": 8, "alpha": 0.0},
            "light": [0.0, 0.5, 1.0], "light_intensity": 2.5, "active": 1,
            "constraints": [
                {"name": "red", "colour": [1.0, 0.0, 0.0], "samples": [1, 2, 3],
                 "edits": {"kd": {"scale": 0.5}}},
                {"name": "keep", "colour": [0.0, 0.5, 1.0], "samples": [10, 11], "edits": {}},
            ], "view": {}}


def set_field(*keys_and_value):
    """A mutation that sets raw[k1][k2]... = value (or deletes it with DELETE)."""
    *keys, value = keys_and_value

    def apply(raw):
        for k in keys[:-1]:
            raw = raw[k]
        raw[keys[-1]] = value
    return apply


C0 = ("constraints", 0)
BAD_FIELDS = {
    "samples-string": (set_field(*C0, "samples", ["x"]), "constraint 0: 'samples' must hold"),
    "samples-float": (set_field(*C0, "samples", [1.7]), "got 1.7"),
    "samples-bool": (set_field(*C0, "samples", [True]), "got True"),
    "samples-negative": (set_field(*C0, "samples", [-1]), "non-negative integers, got -1"),
    "samples-not-list": (set_field(*C0, "samples", 3), "'samples' must be a list"),
    "samples-range": (set_field(*C0, "samples", [1024]), "sample index 1024 is outside"),
    "samples-shared": (set_field(*C0, "samples", [1, 10]),
                       "sample 10 is in two constraints, 0 ('red') and 1 ('keep')"),
    "intensity-string": (set_field("light_intensity", "bright"), "'light_intensity' must be"),
    "intensity-negative": (set_field("light_intensity", -1.0), "positive number, got -1.0"),
    "intensity-nan": (set_field("light_intensity", float("nan")), "'light_intensity'"),
    "active-string": (set_field("active", "x"), "'active' must be a constraint index"),
    "active-range": (set_field("active", 2), "in [-1, 1], got 2"),
    "active-bool": (set_field("active", True), "got True"),
    "colour-name": (set_field(*C0, "colour", "red"), "'colour' must be 3 numbers in [0, 1]"),
    "colour-range": (set_field(*C0, "colour", [1, 2, 3]), "got [1, 2, 3]"),
    "colour-short": (set_field(*C0, "colour", [0.1, 0.2]), "'colour' must be 3 numbers"),
    "name-int": (set_field(*C0, "name", 5), "'name' must be a non-empty string, got 5"),
    "name-empty": (set_field(*C0, "name", " "), "'name' must be a non-empty string"),
    "edits-string": (set_field(*C0, "edits", "x"), "'edits' must be an object"),
    "edits-unknown": (set_field(*C0, "edits", {"nope": {"scale": 1}}), "unknown edit key 'nope'"),
    "constraint-key": (set_field(*C0, "color", [1, 0, 0]), "unknown key(s) color"),
    "constraint-list": (set_field("constraints", {}), "'constraints' must be a list"),
    "top-key": (set_field("lite", 1), "the session has unknown key(s) lite"),
    "light-string": (set_field("light", ["a", 0, 1]), "'light' must be a list of 3 finite"),
    "light-zero": (set_field("light", [0, 0, 0]), "'light' must not be the zero vector"),
    "graph-string": (set_field("graph", "neighbors", "5"), "'graph.neighbors' must be an integer"),
    "graph-float": (set_field("graph", "neighbors", 5.5), "'graph.neighbors' must be an integer"),
    "graph-knn": (set_field("graph", "knn", "fast"), "'graph.knn' must be one of"),
    "graph-range": (set_field("graph", "alpha", 2), "alpha must be in [0, 1]"),
    "graph-key": (set_field("graph", "k", 3), "'graph' has unknown key(s) k"),
    "view-list": (set_field("view", []), "'view' must be an object"),
    "n-samples-string": (set_field("n_samples", "10"), "'n_samples' must be a positive integer"),
    "n-samples-wrong": (set_field("n_samples", 5), "made for 5 samples, the dataset has 1024"),
    "version-bool": (set_field("version", True), "bad session version True"),
    "dataset-int": (set_field("dataset", 5), "names no dataset"),
}


@pytest.mark.parametrize("mutate, problem", BAD_FIELDS.values(), ids=BAD_FIELDS.keys())
def test_each_bad_field_is_one_line_naming_file_and_field(tmp_path, material, mutate, problem):
    raw = good_session(material)
    mutate(raw)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(raw))
    with pytest.raises(InputError) as err:
        load_session(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and problem in msg, msg
    assert "\n" not in msg


def test_the_good_session_and_defaults_load(tmp_path, material):
    path = tmp_path / "good.json"
    path.write_text(json.dumps(good_session(material)))
    doc, _ = load_session(path)
    assert [c.name for c in doc.constraints] == ["red", "keep"]
    assert [c.samples.tolist() for c in doc.constraints] == [[1, 2, 3], [10, 11]]
    assert doc.constraints[1].colour == (0.0, 0.5, 1.0) and doc.active == 1
    assert doc.light_intensity == 2.5 and doc.graph_settings.neighbors == 8
    minimal = {"format": "appedit-viz-session", "version": 1, "dataset": str(material),
               "active": -1, "constraints": [{"samples": [4]}, {"samples": []}]}
    path.write_text(json.dumps(minimal))
    doc, _ = load_session(path)
    assert doc.active == 0 and [c.count for c in doc.constraints] == [1, 0]
    assert doc.constraints[0].colour != doc.constraints[1].colour  # palette colours


def test_version_0_with_edits_of_unknown_strokes_is_refused(tmp_path, material):
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"format": "appedit-viz-session", "version": 0,
                                "dataset": str(material), "strokes": {"a": [1]},
                                "edits": {"b": {"kd": {"scale": 0.5}}}}))
    with pytest.raises(InputError, match="without strokes: b"):
        load_session(path)


def test_gui_with_a_bad_session_exits_2_with_one_line(tmp_path, material):
    pytest.importorskip("PyQt6")
    raw = good_session(material)
    raw["constraints"][0]["samples"] = ["x"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(raw))
    env = dict(os.environ, APPEDIT_VIZ_AUTOSAVE_DIR=str(tmp_path / "autosave"),
               XDG_CONFIG_HOME=str(tmp_path / "config"), QT_QPA_PLATFORM="offscreen")
    proc = subprocess.run([sys.executable, "-m", "appedit_viz.cli", "gui", "--session", str(bad),
                           "--screenshot", str(tmp_path / "x.png")], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert str(bad) in lines[0] and "'samples' must hold" in lines[0]
    assert not (tmp_path / "x.png").exists()


# -- crash recovery keeps what it did not recover -------------------------------------------

def orphan_files(folder, material, n):
    """n autosaves of dead processes, oldest first (distinct mtimes)."""
    folder.mkdir(parents=True, exist_ok=True)
    doc = open_source(str(material))
    paths = []
    for i in range(n):
        proc = subprocess.Popen([sys.executable, "-c", "pass"])
        proc.wait()
        p = folder / f"autosave-{proc.pid}.json"
        save_session(p, doc)
        os.utime(p, (1_000_000 + i, 1_000_000 + i))
        paths.append(p)
    return paths


def test_recover_removes_only_recovered_or_discarded(tmp_path, material):
    from appedit_viz.model.autosave import Choice

    folder = tmp_path / "a"
    old, mid, new = orphan_files(folder, material, 3)
    me = Autosave(folder)
    assert me.orphans() == [new, mid, old]  # newest first
    asked = []

    def ask(path, can_recover):
        asked.append((path, can_recover))
        return {new: Choice.RECOVER, mid: Choice.KEEP, old: Choice.DISCARD}[path]

    assert me.recover(ask, reopen=lambda p: True) == new
    assert asked == [(new, True), (mid, False), (old, False)]
    assert not new.exists() and mid.exists() and not old.exists()
    assert me.orphans() == [mid]


def test_failed_recovery_keeps_the_file_and_offers_the_next(tmp_path, material):
    from appedit_viz.model.autosave import Choice, describe

    folder = tmp_path / "a"
    old, new = orphan_files(folder, material, 2)
    me = Autosave(folder)
    tried = []

    def reopen(path):
        tried.append(path)
        return path == old  # the newest one's dataset moved: opening it fails

    assert me.recover(lambda p, can: Choice.RECOVER, reopen) == old
    assert tried == [new, old] and new.exists() and not old.exists()
    assert me.recover(lambda p, can: Choice.KEEP, reopen) is None and new.exists()
    assert "patches.npz, 0 constraints" in describe(new)
    new.write_text("{")
    assert "unreadable" in describe(new)
