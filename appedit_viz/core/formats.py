"""The dataset-format interface every reader/writer plugin implements.

A format says cheaply whether it can read a path (``identify``: extension or
magic bytes, no parsing), then reads it into a ``MaterialDataset`` (plain
data, never a view) and optionally writes one back. Readers raise
``InputError`` naming the file on malformed input.
"""

from __future__ import annotations

from pathlib import Path

from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError


class DatasetFormat:
    """Base class of format plugins."""

    name: str = ""
    description: str = ""
    extensions: tuple[str, ...] = ()  # lower-case, with the dot; "" for folders
    priority: int = 0  # higher wins when several formats identify a path
    can_write: bool = False

    def identify(self, path: Path) -> bool:
        """Whether this format should read ``path``: cheap checks only."""
        return path.suffix.lower() in self.extensions

    def read(self, path: Path, **options) -> MaterialDataset:
        raise NotImplementedError

    def write(self, path: Path, dataset: MaterialDataset, **options) -> None:
        raise NotImplementedError(f"format '{self.name}' cannot write")



def check_options(options: dict, known: tuple[str, ...], path: Path) -> None:
    """InputError naming ``path`` and every option of ``options`` not in ``known``."""
    unknown = set(options) - set(known)
    if unknown:
        listed = f"known: {', '.join(known)}" if known else "none known"
        raise InputError(f"unknown option(s) {', '.join(sorted(unknown))} ({listed})", path)
