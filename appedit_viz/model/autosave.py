"""Autosave and crash recovery, without Qt.

Each running instance writes ``autosave-<pid>.json`` (a session) into a
per-user folder, atomically, whenever the GUI asks (debounced there). The
session is copied on the caller's thread and encoded and written on a writer
thread, in order, so a large painting never stalls the window. A clean exit
waits for the writes and deletes it. A file whose process is gone was left by a crash: the next
start offers every such file, newest first, and deletes one only once it was
recovered or the user discarded it, so a failed recovery (the dataset moved) or
a second crashed instance never throws work away.
"""

from __future__ import annotations

import contextlib
import copy
import enum
import json
import os
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from appedit_viz.core.atomic import write_text_atomic
from appedit_viz.core.errors import InputError
from appedit_viz.model.document import Document
from appedit_viz.model.session import to_dict


def default_dir() -> Path:
    env = os.environ.get("APPEDIT_VIZ_AUTOSAVE_DIR")
    if env:
        return Path(env)
    state = os.environ.get("XDG_STATE_HOME") or os.path.join(Path.home(), ".local", "state")
    return Path(state) / "appedit-viz" / "autosave"


def pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _write_compact(path: Path, data: dict) -> None:
    """One line of JSON (the C encoder: an indented one is pure Python and several
    times slower); a session file reads the same either way."""
    write_text_atomic(path, json.dumps(data, separators=(",", ":")) + "\n")


class Choice(enum.Enum):
    """What the user wants done with one orphan autosave."""

    RECOVER = "recover"
    DISCARD = "discard"
    KEEP = "keep"  # ask again at the next start


def describe(path: Path) -> str:
    """When an autosave was written and what it holds, to tell orphans apart."""
    try:
        when = time.ctime(path.stat().st_mtime)
        raw = json.loads(path.read_text(encoding="utf-8"))
        dataset = Path(str(raw.get("dataset", "?"))).name
        n = len(raw.get("constraints", []))
    except (OSError, UnicodeDecodeError, ValueError, AttributeError, TypeError):
        return f"{path.name} (unreadable)"
    return f"{when}: {dataset}, {n} constraint{'s' if n != 1 else ''}"


class Autosave:
    """This process's autosave file and the orphans other processes left."""

    def __init__(self, folder: str | os.PathLike | None = None, pid: int | None = None):
        self.folder = Path(folder) if folder else default_dir()
        self.pid = os.getpid() if pid is None else pid
        self.path = self.folder / f"autosave-{self.pid}.json"

    _writer: ThreadPoolExecutor | None = None
    _last: Future | None = None

    def write(self, doc: Document, view: dict | None = None, wait: bool = True) -> None:
        """Write ``doc``'s session; with ``wait`` False return once it is copied (the
        writer thread encodes and writes it; ``flush`` waits, ``failure`` tells)."""
        if doc.source is None:
            return  # nothing to reopen from
        data = copy.deepcopy(to_dict(doc, view))  # what the document holds now
        if self._writer is None:
            self._writer = ThreadPoolExecutor(1, thread_name_prefix="autosave")
        self._last = self._writer.submit(_write_compact, self.path, data)
        if wait:
            self._last.result()

    def flush(self) -> None:
        """Wait until every write asked for is on disk (or failed)."""
        if self._last is not None:
            with contextlib.suppress(OSError, InputError):
                self._last.result()

    def failure(self) -> Exception | None:
        """Why the last write failed (OSError, InputError), if it is done and did."""
        last = self._last
        if last is None or not last.done():
            return None
        err = last.exception()
        return err if isinstance(err, OSError | InputError) else None

    def discard(self) -> None:
        self.flush()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    def orphans(self) -> list[Path]:
        """Autosaves of processes that are no longer running, newest first."""
        if not self.folder.is_dir():
            return []
        found = []
        for p in self.folder.glob("autosave-*.json"):
            try:
                pid = int(p.stem.split("-", 1)[1])
                mtime = p.stat().st_mtime  # another instance may remove it meanwhile
            except (ValueError, OSError):
                continue
            if pid != self.pid and not pid_alive(pid):
                found.append((mtime, p))
        return [p for _, p in sorted(found, reverse=True)]

    def recover(self, ask: Callable[[Path, bool], Choice],
                reopen: Callable[[Path], bool]) -> Path | None:
        """Offer each orphan; return the recovered one.

        ``ask(path, can_recover)`` answers for one orphan (``can_recover`` is
        False once one was recovered: a second would replace it). An orphan is
        removed only after ``reopen`` succeeded or on DISCARD; KEEP, or a
        failed reopen, leaves it for the next start.
        """
        recovered = None
        for path in self.orphans():
            choice = ask(path, recovered is None)
            if choice is Choice.RECOVER and recovered is None and reopen(path):
                recovered = path
                self.remove(path)
            elif choice is Choice.DISCARD:
                self.remove(path)
        return recovered

    @staticmethod
    def remove(path: Path) -> None:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
