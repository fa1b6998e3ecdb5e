"""Atomic output: a crash or a cancel never leaves a half-written file."""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

from appedit_viz.core.errors import InputError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it over ``path`` on success.

    The temporary file keeps ``path``'s suffix (or ``suffix``) so that writers
    that look at the extension behave.
    """
    target = Path(path)
    check_writable(target, folder_ok=False)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=suffix or "".join(target.suffixes) or ".tmp",
            dir=target.parent,
        )
    except OSError as err:
        raise InputError(f"cannot be written ({err.strerror or err})", target) from None
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
    try:
        yield tmp_path
        _replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


RELEASE_BYTES = 1 << 24  # a replaced file this large is released by a helper thread


def _replace(tmp: Path, target: Path) -> None:
    """``os.replace``, with a large replaced file's release left to a helper thread.

    The last close of a replaced file frees its pages and blocks in the calling
    thread (about 0.1 s per 200 MB here); the old file is held open across the
    rename, so that cost moves to the helper's close, beside the caller's next
    steps. POSIX only (elsewhere an open file cannot be replaced).
    """
    old = None
    if os.name == "posix":
        with contextlib.suppress(OSError):
            old = os.open(target, os.O_RDONLY | os.O_NONBLOCK)
            info = os.fstat(old)
            if not stat.S_ISREG(info.st_mode) or info.st_size < RELEASE_BYTES:
                os.close(old)
                old = None
    try:
        os.replace(tmp, target)
    finally:
        if old is not None:
            threading.Thread(target=os.close, args=(old,), name="release-replaced").start()


def check_writable(path: str | os.PathLike, folder_ok: bool = False) -> None:
    """Raise InputError now if ``path`` cannot be written, before any long work."""
    target = Path(path)
    if target.is_dir() and not folder_ok:
        raise InputError("is a folder, not a file", target)
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"cannot be created: {parent} is not a folder", target)
    if not os.access(parent, os.W_OK):
        raise InputError("cannot be written (permission denied)", target)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and move the result to ``path`` atomically."""
    with atomic_path(path) as tmp:
        write(tmp)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
