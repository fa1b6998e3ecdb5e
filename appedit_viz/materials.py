"""Open and save materials through the format plugins, with every check.

This is where a file becomes a dataset plus a matching BRDF model: the
format plugin reads plain data, then the model named in it is resolved and
its schema checked against the data.
"""

from __future__ import annotations

import os
from pathlib import Path

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.dataset import MaterialDataset
from appedit_viz.core.errors import InputError
from appedit_viz.plugins import brdf_model, dataset_format, format_for


def load_material(
    path: str | os.PathLike, fmt: str | None = None, **options
) -> tuple[MaterialDataset, BRDFModel]:
    """Read ``path`` and resolve its BRDF model; InputError names the file."""
    p = Path(os.fspath(path))
    if not p.exists():
        raise InputError("no such file or folder", p)
    reader = dataset_format(fmt) if fmt else format_for(p)
    try:
        dataset = reader.read(p, **options)
        model = check_material(dataset)
    except InputError as err:
        raise err.with_path(p) from None
    return dataset, model


def check_material(dataset: MaterialDataset) -> BRDFModel:
    """The dataset's model, after checking names, shapes and value ranges."""
    model = brdf_model(dataset.model, dataset.param_names)
    problem = model.check_params(dataset.params)
    if problem:
        raise InputError(problem)
    return model


def save_material(path: str | os.PathLike, dataset: MaterialDataset, fmt: str | None = None,
                  **options) -> None:
    """Write through the format that claims ``path`` (atomically, by the plugin)."""
    p = Path(os.fspath(path))
    writer = dataset_format(fmt) if fmt else format_for(p, writing=True)
    if not writer.can_write:
        raise InputError(f"format '{writer.name}' cannot write", p)
    writer.write(p, dataset, **options)
