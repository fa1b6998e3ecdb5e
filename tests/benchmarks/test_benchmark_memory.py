"""Peak memory: a child's is its own, a block's sees its short peak and not earlier ones."""

import numpy as np
import pytest

from benchmarks.memory import PeakRSS, run_process


def test_child_process_peak_is_its_own_not_the_parents(tmp_path):
    ballast = np.ones(64 * 2**20 // 8)  # make this process visibly larger than a bare python
    seconds, mb = run_process("x = bytearray(40 * 2**20); x[::4096] = b'1' * len(x[::4096])",
                              [], tmp_path)
    assert seconds > 0 and 40 <= mb < 40 + 200 and ballast.sum() > 0
    with pytest.raises(RuntimeError, match="failed"):
        run_process("raise SystemExit(3)", ["x"], tmp_path)


def test_a_child_process_imports_the_benchmark_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    seconds, _ = run_process("import benchmarks.baseline", [], tmp_path)
    assert seconds > 0


def test_peak_memory_of_a_block_sees_a_short_peak_and_not_the_earlier_ones():
    big = np.ones(300 * 2**20 // 8)  # an earlier peak the next block must not report
    del big
    with PeakRSS() as quiet:
        np.ones(8)
    with PeakRSS() as spike:
        short = np.ones(120 * 2**20 // 8)  # touched, then freed inside the block
        del short
    assert spike.mb - quiet.mb >= 110
    assert quiet.mb < spike.mb < quiet.mb + 200
