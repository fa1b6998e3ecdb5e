"""``python -m benchmarks.methods`` runs and tabulates what it measured."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]


def _module():
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))  # benchmarks/ is a top-level folder, not installed
    return importlib.import_module("benchmarks.methods")


def test_small_benchmark_writes_a_table_of_every_method(tmp_path, capsys):
    bench = _module()
    out = tmp_path / "table.md"
    assert bench.main(["--size", "small", "--setups", "maple", "--methods",
                       "appwand,kmeans,image-space", "--seeds", "0,1", "--out", str(out)]) == 0
    rows = [line for line in out.read_text().splitlines() if line.startswith("| maple")]
    assert [r.split("|")[3].strip() for r in rows] == ["appwand", "kmeans", "image-space"]
    appwand, _, image_space = (r.split("|") for r in rows)
    assert appwand[6].strip() == "1.00x"
    assert float(appwand[8].split()[0]) == 1.0  # worst-class accuracy
    assert float(image_space[8].split()[0]) < 0.9  # maple's disjoint spots defeat it


def test_unknown_setup_or_method_exits_2(capsys):
    bench = _module()
    assert bench.main(["--setups", "fig99"]) == 2
    assert bench.main(["--methods", "nope"]) == 2
    assert "unknown set-up or method" in capsys.readouterr().err
