"""``propagate --method`` and ``compare`` through the command line."""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest

from appedit_viz.cli import main


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("methods")
    data = folder / "p.npz"
    assert main(["-q", "demo", "patches", "--out", str(data), "--size", "32", "--seed", "3"]) == 0
    labels = np.load(data)["labels"]
    edits = folder / "e.json"
    edits.write_text(json.dumps({"constraints": [
        {"name": "a", "samples": np.flatnonzero(labels == 0)[:5].tolist(),
         "edit": {"kd": {"scale": 0.5}}},
        {"name": "b", "samples": np.flatnonzero(labels == 1)[:5].tolist(), "edit": {}},
    ]}))
    np.save(folder / "labels.npy", labels)
    return folder, data, edits, labels


def assert_rejected(files, capsys, command, out_name, flags, message) -> None:
    """``command`` with ``flags`` exits 2 with one error line holding ``message``, writing
    no output."""
    folder, data, edits, _ = files
    out = folder / out_name
    assert main(["-q", command, str(data), "--edits", str(edits), "--out", str(out),
                 *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and message in err
    assert not out.exists()


def test_compare_reports_time_memory_scores_and_images(files):
    folder, data, edits, labels = files
    out = folder / "r.json"
    before = data.read_bytes()
    assert main(["-q", "compare", str(data), "--edits", str(edits), "--methods",
                 "appwand,kmeans,appprop", "--method-option", "appprop.samples=30",
                 "--labels", str(folder / "labels.npy"), "--out", str(out)]) == 0
    assert data.read_bytes() == before
    report = json.loads(out.read_text())
    rows = {r["method"]: r for r in report["methods"]}
    assert list(rows) == ["appwand", "kmeans", "appprop"]
    assert rows["appprop"]["settings"]["samples"] == 30
    for row in rows.values():
        assert row["seconds"] > 0 and row["peak_memory_mb"] >= 0
        assert set(row["scores"]["per_class"]) == {"0", "1"}
        assert row["scores"]["scored_samples"] == len(labels)
        for name in ("a", "b"):
            img = iio.imread(folder / row["images"][name])
            assert img.shape == (32, 32, 3)
    assert rows["appwand"]["scores"]["worst_accuracy"] == 1.0
    assert rows["kmeans"]["scores"]["worst_accuracy"] == 1.0
    # the painted strokes of 'a' are bright in a's picture, those of 'b' dark
    img = iio.imread(folder / rows["appwand"]["images"]["a"]).astype(int).sum(axis=2).ravel()
    assert img[labels == 0].mean() > img[labels == 1].mean() + 100


def test_propagate_with_a_method_applies_its_influence(files):
    folder, data, edits, labels = files
    out = folder / "km.npz"
    assert main(["-q", "propagate", str(data), "--edits", str(edits), "--out", str(out),
                 "--method", "kmeans", "--method-option", "max_iter=50"]) == 0
    before, after = np.load(data)["params"], np.load(out)["params"]
    np.testing.assert_allclose(after[labels == 0, :3], 0.5 * before[labels == 0, :3])
    np.testing.assert_array_equal(after[labels == 1], before[labels == 1])


@pytest.mark.parametrize("flags, message", [
    (["--method", "nope"], "unknown propagation method 'nope'"),
    (["--method", "appprop", "--method-option", "samples=5000"],
     "option 'samples' (5000) exceeds the number of samples (1024)"),
    (["--method", "appprop", "--method-option", "samples=0"], "must be in [2, 100000]"),
    (["--method", "cmeans", "--method-option", "m=0.5"], "must be in [1.05, 10]"),
    (["--method", "cmeans", "--method-option", "m"], "must be key=value"),
    (["--method", "kmeans", "--method-option", "max_iter=2.5"], "must be an integer"),
])
def test_bad_method_input_is_one_line_and_exit_2(files, capsys, flags, message):
    assert_rejected(files, capsys, "propagate", "bad.npz", flags, message)


@pytest.mark.parametrize("extra, message", [
    (["--methods", "appwand,bogus"], "unknown propagation method 'bogus'"),
    (["--methods", "appwand,appwand"], "names a method twice"),
    (["--methods", "appprop", "--method-option", "appprop.samples=2000"],
     "exceeds the number of samples"),
    (["--methods", "appwand", "--method-option", "kmeans.tol=1"], "METHOD.KEY=VALUE"),
    (["--methods", "appwand", "--labels", "missing.npy"], "cannot read labels"),
])
def test_bad_compare_input_is_one_line_and_exit_2(files, capsys, extra, message):
    assert_rejected(files, capsys, "compare", "bad.json", extra, message)


def test_compare_rejects_labels_of_the_wrong_length(files, capsys):
    folder, data, edits, _ = files
    np.save(folder / "short.npy", np.zeros(10, dtype=np.int64))
    assert main(["-q", "compare", str(data), "--edits", str(edits), "--methods", "kmeans",
                 "--labels", str(folder / "short.npy"), "--out", str(folder / "x.json")]) == 2
    assert "10 labels for 1024 samples" in capsys.readouterr().err
