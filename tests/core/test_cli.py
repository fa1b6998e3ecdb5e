"""The command line as a user runs it: real processes, real files."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.interchange import read_npz, write_npz

CLI = [sys.executable, "-m", "appedit_viz.cli", "-q"]


def run(*args, cwd=None):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture()
def material(tmp_path, patches_small):
    path = tmp_path / "in.npz"
    write_npz(path, patches_small)
    return path


def edits_file(tmp_path, ds, **extra):
    patch = ds.extras["patch"]
    doc = {"alpha": 0.0, "neighbors": 10, "constraints": [
        {"name": "gold", "samples": np.flatnonzero(patch == 0)[:10].tolist(),
         "edit": {"kd": {"scale": [1.4, 1.0, 0.5]}, "alpha": {"scale": 0.5}}},
        {"name": "keep", "samples": np.flatnonzero(patch == -1)[::300].tolist(), "edit": {}},
    ]}
    doc.update(extra)
    path = tmp_path / "edits.json"
    path.write_text(json.dumps(doc))
    return path, doc


def test_propagate_end_to_end(tmp_path, material, patches_small):
    edits, _ = edits_file(tmp_path, patches_small)
    out, infl, rep = tmp_path / "out.npz", tmp_path / "infl.npz", tmp_path / "report.json"
    r = run("propagate", material, "--edits", edits, "--out", out, "--influence", infl,
            "--report", rep, "--solver", "multigrid", "--tol", "1e-9")
    assert r.returncode == 0, r.stderr
    edited = read_npz(out)
    labels = patches_small.extras["labels"]
    ratio = edited.params[:, 0] / patches_small.params[:, 0]
    assert np.median(ratio[labels == 1]) > 1.35
    np.testing.assert_allclose(np.median(ratio[labels == 0]), 1.0, atol=0.02)
    assert np.array_equal(edited.extras["labels"], labels)  # every input key kept
    with np.load(infl) as f:
        assert f["influence"].shape == (2, patches_small.n_samples)
        assert f["influence"].dtype == np.float32 and list(f["names"]) == ["gold", "keep"]
    report = json.loads(rep.read_text())
    for key in ("samples", "nnz_A", "components", "components_without_constraints", "timings"):
        assert key in report
    assert set(report["timings"]) >= {"features", "graph", "solve"}
    assert 0 < report["files"]["read_seconds"] < 60 and 0 < report["files"]["write_seconds"] < 60
    assert all(c["relative_residual"] <= 1.01e-9 for c in report["constraints"])


def test_flags_override_the_edit_file(tmp_path, material, patches_small):
    edits, _ = edits_file(tmp_path, patches_small, alpha=0.9)
    rep = tmp_path / "r.json"
    r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz",
            "--alpha", "0", "--neighbors", "6", "--report", rep)
    assert r.returncode == 0, r.stderr
    report = json.loads(rep.read_text())
    assert report["graph"]["alpha"] == 0.0 and report["graph"]["neighbors"] == 6


def test_info_graph_demo_and_plugins(tmp_path, material):
    info = run("info", material)
    assert info.returncode == 0 and "ward" in info.stdout and "4096" in info.stdout
    graph = run("graph", material, "--json")
    stats = json.loads(graph.stdout)
    assert stats["samples"] == 4096 and stats["degree_min"] >= 10 and stats["nnz_A"] > 4096 * 10
    demo = run("demo", "patches", "--out", tmp_path / "d.npz", "--size", "32")
    assert demo.returncode == 0 and read_npz(tmp_path / "d.npz").n_samples == 1024
    plugins = run("plugins")
    assert plugins.returncode == 0 and "ward" in plugins.stdout and "lafortune" in plugins.stdout


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def bad_npz(tmp_path, ds, **changes):
    arrays = {"model": np.array(ds.model), "param_names": np.array(ds.param_names),
              "params": ds.params.copy(), "positions": ds.positions}
    arrays.update(changes)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


def nan_params(ds):
    p = ds.params.copy()
    p[5, 2] = np.nan
    return p


def big_params(ds):
    p = ds.params.copy()
    p[7, 6] = 3.0
    return p


BAD_INPUTS = {
    "missing file": (lambda t, d: t / "nope.npz", None, "no such file"),
    "not an npz": (lambda t, d: (t / "x.npz").write_text("junk") and t / "x.npz", None,
                   "not an .npz archive"),
    "missing keys": (lambda t, d: bad_npz(t, d, positions=None), None, "missing key"),
    "param names": (lambda t, d: bad_npz(t, d, param_names=np.array(list("abcdefg"))), None,
                    "do not match model 'ward'"),
    "unknown model": (lambda t, d: bad_npz(t, d, model=np.array("phong")), None,
                      "unknown BRDF model 'phong'"),
    "nan": (lambda t, d: bad_npz(t, d, params=nan_params(d)), None, "non-finite"),
    "out of range": (lambda t, d: bad_npz(t, d, params=big_params(d)), None,
                     "outside its valid range"),
    "index out of range": (None, {"constraints": [{"name": "a", "samples": [99999]}]},
                           "out of range"),
    "sample in two": (None, {"constraints": [{"name": "a", "samples": [1, 2]},
                                             {"name": "b", "samples": [2]}]},
                      "sample 2 is in two constraints"),
    "no constraints": (None, {"constraints": []}, "no constraints"),
    "unknown edit key": (None, {"constraints": [{"name": "a", "samples": [1],
                                                 "edit": {"shine": {"scale": 2}}}]},
                         "unknown edit key 'shine'"),
    "unknown op": (None, {"constraints": [{"name": "a", "samples": [1],
                                           "edit": {"kd": {"rotate": 2}}}]},
                   "unknown operation 'rotate'"),
    "unknown top key": (None, {"constraints": [{"name": "a", "samples": [1]}], "alhpa": 1},
                        "unknown key"),
    "malformed json": (None, "{not json", "malformed JSON"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_gives_one_line_exit_2_and_no_output(tmp_path, material, patches_small, case):
    make_input, edit_doc, message = BAD_INPUTS[case]
    src = make_input(tmp_path, patches_small) if make_input else material
    edits = tmp_path / "edits.json"
    if edit_doc is None:
        edits_file(tmp_path, patches_small)
    else:
        edits.write_text(edit_doc if isinstance(edit_doc, str) else json.dumps(edit_doc))
    before = {p: digest(p) for p in tmp_path.iterdir() if p.is_file()}
    out = tmp_path / "out.npz"
    r = run("propagate", src, "--edits", edits, "--out", out, "--report", tmp_path / "r.json")
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert message in lines[0], lines[0]
    named = src if make_input else edits
    assert str(named) in lines[0]
    assert not out.exists() and not (tmp_path / "r.json").exists()
    assert {p: digest(p) for p in tmp_path.iterdir() if p.is_file()} == before


def test_the_headless_demo_recovers_the_ground_truth(tmp_path):
    r = run("headless-demo", "--out-dir", tmp_path)
    assert r.returncode == 0, r.stderr
    assert "accuracy against the ground truth 1.000" in r.stdout or "0.99" in r.stdout
    assert (tmp_path / "patches_edited.npz").exists()


def test_warm_up_compiles_the_neighbour_search_once():
    r = run("warm-up")
    assert r.returncode == 0, r.stderr
    assert "compiled" in r.stdout and "solver kernels ready" in r.stdout
    assert "fused shading of cook_torrance, metallic_roughness, ward ready" in r.stdout
    from appedit_viz.core.knn import descent_compiled

    assert descent_compiled()


def test_solver_kernels_load_from_numbas_cache_in_a_new_process():
    """Jitted closures missed the cache in every process (~1 s each start): no more."""
    code = ("from appedit_viz.core.kernels import compiled\n"
            "k = compiled()\n"
            "print(sum(sum(f.stats.cache_misses.values()) for f in "
            "(k.spmm, k.pass1, k.pass2, k.pass3, k.pass4, k.cg_update, k.new_direction)))")
    for _attempt in range(2):  # the first may compile (a fresh checkout); the second must not
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True)
    assert r.stdout.strip() == "0", r.stdout


def test_unwritable_outputs_fail_before_any_work(tmp_path, material, patches_small):
    edits, _ = edits_file(tmp_path, patches_small)
    (tmp_path / "folder").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = {
        "--out": (["--out", tmp_path / "afile" / "o.npz"], "is not a folder"),
        "--report": (["--out", tmp_path / "o.npz", "--report", tmp_path / "folder"],
                     "is a folder"),
        "format": (["--out", tmp_path / "o.obj"], "no installed format can write"),
    }
    for flags, message in cases.values():
        r = run("propagate", material, "--edits", edits, *flags)
        assert r.returncode == 2 and message in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
        assert "[features]" not in r.stderr  # nothing was computed
    assert not (tmp_path / "o.npz").exists()


@pytest.mark.parametrize("doc, message", [
    ({"neighbors": True}, "'neighbors' must be int, got True"),
    ({"neighbors": 10.7}, "'neighbors' must be int"),
    ({"alpha": "0.3"}, "'alpha' must be a number"),
    ({"neighbors": 0}, "'neighbors': neighbors must be in [1, 200]"),
    ({"solver": "gauss"}, "'solver': unknown solver 'gauss' (choose multigrid, pyamg, jacobi, "
                          "direct, auto)"),
])
def test_edit_file_settings_are_strictly_typed(tmp_path, material, patches_small, doc, message):
    edits, _ = edits_file(tmp_path, patches_small, **doc)
    r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz")
    assert r.returncode == 2 and message in r.stderr and str(edits) in r.stderr, r.stderr


def test_a_bad_flag_is_blamed_on_the_flag(tmp_path, material, patches_small):
    edits, _ = edits_file(tmp_path, patches_small)
    r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz",
            "--neighbors", "0")
    assert r.returncode == 2 and "--neighbors: neighbors must be in [1, 200]" in r.stderr
    assert str(edits) not in r.stderr


def test_a_single_sample_is_one_node_and_takes_its_edit(tmp_path, patches_small):
    one = tmp_path / "one.npz"
    write_npz(one, MaterialDataset("ward", patches_small.param_names,
                                   patches_small.params[:1], patches_small.positions[:1]))
    edit = {"kd": {"scale": 0.5}}
    (tmp_path / "e.json").write_text(json.dumps({"constraints": [{"samples": [0],
                                                                  "edit": edit}]}))
    r = run("propagate", one, "--edits", tmp_path / "e.json", "--out", tmp_path / "o.npz")
    assert r.returncode == 0, r.stderr
    edited = np.load(tmp_path / "o.npz")["params"]
    np.testing.assert_allclose(edited[0, :3], 0.5 * patches_small.params[0, :3], rtol=1e-9)


def test_the_feature_transform_can_be_chosen_and_is_reported(tmp_path, material, patches_small):
    edits, _ = edits_file(tmp_path, patches_small, features="linear")
    rep = tmp_path / "r.json"
    r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz", "--report", rep)
    assert r.returncode == 0, r.stderr
    assert json.loads(rep.read_text())["feature_transform"] == "linear"
    r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz", "--report", rep,
            "--features", "sqrt")
    assert r.returncode == 0 and json.loads(rep.read_text())["feature_transform"] == "sqrt"


def test_solvers_by_name_old_names_still_work_and_an_unknown_flag_is_one_line(
        tmp_path, material, patches_small):
    edits, _ = edits_file(tmp_path, patches_small, solver="cg")  # an edit file's old name
    rep = tmp_path / "r.json"
    r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz", "--report", rep)
    assert r.returncode == 0 and json.loads(rep.read_text())["solver"] == "jacobi", r.stderr
    for flag, name in (("pyamg", "pyamg"), ("amg", "multigrid"), ("direct", "direct")):
        r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz",
                "--report", rep, "--solver", flag)
        assert r.returncode == 0 and json.loads(rep.read_text())["solver"] == name, r.stderr
    r = run("propagate", material, "--edits", edits, "--out", tmp_path / "o.npz",
            "--solver", "gauss")
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "appedit-viz: error: --solver: unknown solver 'gauss' (choose multigrid, pyamg, jacobi, "
        "direct, auto)"], r.stderr


def test_only_the_process_command_line_freezes_the_collector_before_exit(monkeypatch, capsys):
    """``main()`` (the script's call) spares the exiting interpreter its last collection;
    ``main(argv)`` from a caller that goes on leaves the collector alone."""
    import gc

    from appedit_viz.cli import main

    gc.unfreeze()
    try:
        assert main(["plugins"]) == 0
        assert gc.get_freeze_count() == 0
        monkeypatch.setattr(sys, "argv", ["appedit-viz", "plugins"])
        assert main() == 0
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
    assert "npz" in capsys.readouterr().out
