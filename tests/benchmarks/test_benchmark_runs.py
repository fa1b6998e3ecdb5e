"""The benchmark's figures of one small case, its report, its start settings, its CLI."""

import numpy as np
import pytest

from appedit_viz.core.errors import InputError
from appedit_viz.core.propagation import PropagationSettings, Propagator
from benchmarks import runs
from benchmarks.__main__ import main
from benchmarks.report import NOTES
from benchmarks.starts import START_SETTINGS, StartSetting


@pytest.fixture(scope="module")
def measured(case):
    """The real measurement of the tiny case, minus the two propagate subprocesses."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runs, "run_process", lambda code, argv, folder: (1.0, 100.0))
        mp.setattr(runs, "param_difference", lambda a, b: 0.0)
        return runs.bench_case(case, 1, lambda msg: None)


def test_bench_case_figures_are_complete_and_accurate(case, measured):
    m = measured["median"]
    for key in ("ours.features", "ours.graph", "ours.solver_setup", "ours.solve", "ours.added",
                "ours.edit_value", "ours.alpha_graph", "base.features", "base.graph",
                "base.solve", "ours.e2e", "base.e2e", "knn.exact", "knn.descent16",
                "solver.jacobi", "solver.pyamg", "solver.mg5", "solver.mg8", "base.matvec"):
        assert key in m and np.isfinite(m[key]) and m[key] >= 0, key
    assert m["ours.solve.error"] < 1e-3 and m["ours.added.error"] < 1e-3
    assert m["solver.mg8.error"] < 1e-6
    assert m["knn.descent16.recall"] > 0.95
    assert np.isfinite(m["ours.added.visual"]) and m["ours.added.visual"] <= m["ours.added"]
    assert measured["info"]["nnz_A"] > case.dataset.n_samples * 10
    for i in range(len(START_SETTINGS)):  # the added stroke under every start setting
        assert 0 <= m[f"start.{i}.e2"] <= m[f"start.{i}.e1"] < 1, i
        assert 0 < m[f"start.{i}.t1"] < m[f"start.{i}.t2"] <= m[f"start.{i}.visual"], i
    assert m["start.0.e1"] < m["start.1.e1"]  # the corrected start is what makes it close


def test_a_start_setting_is_applied_and_the_previous_one_restored(case):
    mg = Propagator(case.dataset, case.model, PropagationSettings()).multigrid()
    before = StartSetting.of(mg)
    setting = StartSetting("test", cycle_sweeps=2, corrected=False, sweeps=3, steps=4,
                           cold_steps=6, omega=0.5)
    setting.apply(mg)
    assert StartSetting.of(mg) == StartSetting("current", 2, False, 3, 4, 6, 0.5)
    before.apply(mg)
    assert StartSetting.of(mg) == before and before == StartSetting("current")
    assert START_SETTINGS[0] == StartSetting("default")  # the first row is the shipped start


def test_bench_report_has_every_field_and_is_written(tmp_path, monkeypatch, measured):
    monkeypatch.setattr(runs, "bench_case", lambda case, repeats, log: measured)
    out = tmp_path / "perf.md"
    notes = f"{NOTES}\n\nHand-written: 1.4 s before, 0.7 s after.\n"
    out.write_text("# Performance\n\nan older run\n\n" + notes)
    assert main(["--sizes", "1200", "--repeats", "1", "--out", str(out), "--quiet"]) == 0
    text = out.read_text()
    assert "an older run" not in text and text.endswith("\n\n" + notes)  # the notes are kept
    for heading in ("## Data", "## Table 1", "## The interactive loop", "## kNN backends",
                    "## Solvers", "## First preview after a stroke"):
        assert heading in text
    assert "cores" in text and "Command: `python -m benchmarks --sizes 1200 --repeats 1" in text
    source = "| tiny | clustered Ward stand-in, 2500 samples | 2500 |"
    assert source in text
    gauge = f"| {measured['median']['base.matvec'] * 1000:.1f} ms |"
    assert [line for line in text.splitlines() if line.startswith(source)][0] \
        .endswith(gauge)  # the machine's speed gauge closes the data row
    assert text.count("| tiny |") == 30 + len(START_SETTINGS)  # one row per figure


def test_bad_arguments_are_one_line_errors_with_status_2(capsys):
    assert main(["--sizes", "1000", "--repeats", "0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "python -m benchmarks: error: --repeats must be at least 1, got 0"
    with pytest.raises(InputError, match="repeats"):
        runs.run_bench(["1000"], repeats=0, quiet=True)
