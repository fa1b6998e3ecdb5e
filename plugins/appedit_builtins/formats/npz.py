"""The core's NPZ interchange format as a plugin (see docs/formats.md)."""

from __future__ import annotations

from pathlib import Path

from appedit_viz.core.formats import DatasetFormat
from appedit_viz.core.interchange import read_npz, write_npz


class NpzFormat(DatasetFormat):
    name = "npz"
    description = "appedit-viz interchange (.npz, numpy arrays, no pickles)"
    extensions = (".npz",)
    can_write = True

    def read(self, path: Path, **options):
        return read_npz(path)

    def write(self, path: Path, dataset, **options):
        write_npz(path, dataset, compressed=options.get("compressed"))
