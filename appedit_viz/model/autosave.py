"""Autosave and crash recovery, without Qt.

Each running instance writes ``autosave-<pid>.json`` (a session) into a
per-user folder, atomically, whenever the GUI asks (debounced there). A clean
exit deletes it. A file whose process is gone was left by a crash: the next
start offers every such file, newest first, and deletes one only once it was
recovered or the user discarded it, so a failed recovery (the dataset moved) or
a second crashed instance never throws work away.
"""

from __future__ import annotations

import contextlib
import enum
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

from appedit_viz.model.document import Document
from appedit_viz.model.session import save_session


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

    def write(self, doc: Document, view: dict | None = None) -> None:
        if doc.source is None:
            return  # nothing to reopen from
        save_session(self.path, doc, view)

    def discard(self) -> None:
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
