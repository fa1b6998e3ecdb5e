"""Atomic outputs: a replaced output is whole, and a large one's old file is released."""

import os
import threading

import pytest

from appedit_viz.core import atomic
from appedit_viz.core.atomic import write_atomic


def _open_fds() -> set[str]:
    return set(os.listdir("/proc/self/fd"))


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc (Linux)")
@pytest.mark.parametrize("size", [1000, 3 * 2**20])
def test_replacing_an_output_leaves_the_new_content_and_releases_the_old(
        tmp_path, monkeypatch, size):
    """Small and large old files alike: the target holds the new bytes, no temporary is
    left, and the old file's descriptor (held by a helper when large) is closed."""
    monkeypatch.setattr(atomic, "RELEASE_BYTES", 2**20)
    target = tmp_path / "out.bin"
    target.write_bytes(b"o" * size)
    before = _open_fds()
    write_atomic(target, lambda tmp: tmp.write_bytes(b"new"))
    for thread in threading.enumerate():
        if thread.name == "release-replaced":
            thread.join()
    assert target.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]
    assert _open_fds() <= before


def test_a_failed_write_keeps_the_old_output(tmp_path, monkeypatch):
    monkeypatch.setattr(atomic, "RELEASE_BYTES", 1)
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")

    def fail(tmp):
        tmp.write_bytes(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError):
        write_atomic(target, fail)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]
