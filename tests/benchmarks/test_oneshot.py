"""The one-shot stage breakdown: both sides really run, and every stage is accounted for."""

import numpy as np

from benchmarks import baseline
from benchmarks.oneshot import BASE_STAGES, OUR_STAGES, main, measure, render


def test_both_sides_run_in_fresh_processes_and_their_stages_fit_their_wall_time(capsys):
    result = measure("3000", 1, lambda msg: None)
    ours, base = result["runs"]["ours"][0], result["runs"]["base"][0]
    # Jacobi converges on 3,000 nodes: no multigrid set-up (its row then reads "-")
    assert set(OUR_STAGES) - set(ours["stages"]) == {"solver_setup"}
    assert ours["solver"] == "jacobi" and set(BASE_STAGES) == set(base["stages"])
    for run in (ours, base):
        staged = sum(v for k, v in run["stages"].items() if k in OUR_STAGES)
        assert all(v >= 0 for v in run["stages"].values())
        assert 0 < staged < run["wall"] and run["cpu"] > 0 and run["mb"] > 50
    assert ours["nodes"] == 3000 and result["difference"] < 0.05
    text = "\n".join(render(result))
    assert "| features |" in text and "| solver_setup | - | - |" in text
    assert "Ratio ours / baseline: wall" in text


def test_the_baseline_stage_clock_changes_nothing_it_times(tmp_path):
    from benchmarks.data import load_case, make_strokes
    from benchmarks.runs import param_difference, write_inputs

    case = load_case("2000")
    material, edits = write_inputs(case, make_strokes(case.dataset), tmp_path)
    timings: dict = {}
    baseline.propagate(str(material), str(edits), str(tmp_path / "a.npz"), timings=timings)
    baseline.propagate(str(material), str(edits), str(tmp_path / "b.npz"))
    assert list(timings) == list(BASE_STAGES) and np.isfinite(list(timings.values())).all()
    assert param_difference(tmp_path / "a.npz", tmp_path / "b.npz") == 0.0


def test_bad_repeats_and_datasets_are_one_line_errors(capsys):
    assert main(["3000", "--repeats", "0"]) == 2
    assert main(["no-such-demo", "--repeats", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("python -m benchmarks.oneshot: error:") for line in err)
