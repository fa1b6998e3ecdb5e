"""Autosave and crash recovery, without Qt.

Each running instance writes ``autosave-<pid>.json`` (a session) into a
per-user folder, atomically, whenever the GUI asks (debounced there). A clean
exit deletes it. A file whose process is gone was left by a crash: the next
start offers to recover it.
"""

from __future__ import annotations

import contextlib
import os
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
        out = []
        for p in self.folder.glob("autosave-*.json"):
            try:
                pid = int(p.stem.split("-", 1)[1])
            except ValueError:
                continue
            if pid != self.pid and not pid_alive(pid):
                out.append(p)
        return sorted(out, key=lambda p: p.stat().st_mtime, reverse=True)

    @staticmethod
    def remove(path: Path) -> None:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
