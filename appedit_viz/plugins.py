"""Plugin discovery: BRDF models, dataset formats, demo generators and propagation methods.

Built-ins and third-party packages register the same way, through entry
points in the groups below. Entry points are loaded lazily, on first use of
a name; a plugin that fails to load is reported (``load_errors``) and the
others keep working.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from appedit_viz.core.brdf import BRDFModel
from appedit_viz.core.errors import InputError
from appedit_viz.core.formats import DatasetFormat

GROUPS = {
    "brdf": "appedit_viz.brdf",
    "format": "appedit_viz.formats",
    "demo": "appedit_viz.demos",
    "method": "appedit_viz.methods",
}


@dataclass
class PluginInfo:
    kind: str
    name: str
    target: str  # "module:attribute"
    distribution: str
    version: str
    error: str | None = None


class Registry:
    """Name -> loaded plugin object per kind, filled lazily from entry points."""

    def __init__(self) -> None:
        self._entries: dict[str, dict[str, metadata.EntryPoint]] = {k: {} for k in GROUPS}
        self._loaded: dict[str, dict[str, object]] = {k: {} for k in GROUPS}
        self._errors: dict[tuple[str, str], str] = {}
        self._discovered = False

    def discover(self) -> None:
        if self._discovered:
            return
        for kind, group in GROUPS.items():
            for ep in metadata.entry_points(group=group):
                self._entries[kind].setdefault(ep.name, ep)
        self._discovered = True

    def register(self, kind: str, name: str, obj: object) -> None:
        """Register a plugin object directly (tests, scripts, embedded use)."""
        self._loaded[kind][name] = obj

    def names(self, kind: str) -> list[str]:
        self.discover()
        return sorted(set(self._entries[kind]) | set(self._loaded[kind]))

    def get(self, kind: str, name: str):
        self.discover()
        if name in self._loaded[kind]:
            return self._loaded[kind][name]
        ep = self._entries[kind].get(name)
        if ep is None:
            known = ", ".join(self.names(kind)) or "none installed"
            raise InputError(f"unknown {_label(kind)} '{name}' (installed: {known})")
        try:
            obj = ep.load()
        except Exception as err:  # a broken plugin must not take the others down
            msg = f"{type(err).__name__}: {err}"
            self._errors[(kind, name)] = msg
            raise InputError(f"{_label(kind)} plugin '{name}' failed to load ({msg})") from None
        self._loaded[kind][name] = obj
        return obj

    def info(self) -> list[PluginInfo]:
        """Every installed plugin, loading each to report failures."""
        self.discover()
        rows: list[PluginInfo] = []
        for kind in GROUPS:
            for name in self.names(kind):
                ep = self._entries[kind].get(name)
                dist = getattr(ep, "dist", None) if ep else None
                try:
                    self.get(kind, name)
                    error = None
                except InputError:
                    error = self._errors.get((kind, name), "failed to load")
                rows.append(PluginInfo(
                    kind=kind, name=name, target=ep.value if ep else "(registered at run time)",
                    distribution=dist.metadata["Name"] if dist else "-",
                    version=dist.version if dist else "-", error=error,
                ))
        return rows

    @property
    def load_errors(self) -> dict[tuple[str, str], str]:
        return dict(self._errors)


def _label(kind: str) -> str:
    return {"brdf": "BRDF model", "format": "format", "demo": "demo",
            "method": "propagation method"}[kind]


REGISTRY = Registry()


def brdf_model(name: str, param_names=None) -> BRDFModel:
    """An instance of model ``name``, matched to ``param_names`` when given."""
    cls = REGISTRY.get("brdf", name)
    if param_names is None:
        return cls()
    return cls.for_param_names(tuple(param_names))


def dataset_format(name: str) -> DatasetFormat:
    return REGISTRY.get("format", name)()


def formats() -> list[DatasetFormat]:
    out = []
    for name in REGISTRY.names("format"):
        try:
            out.append(dataset_format(name))
        except InputError:
            continue  # reported by `appedit-viz plugins`
    return out


def format_for(path: str | os.PathLike, writing: bool = False) -> DatasetFormat:
    """The highest-priority format that identifies ``path``."""
    p = Path(os.fspath(path))
    candidates = [f for f in formats() if (f.can_write or not writing) and f.identify(p)]
    if not candidates:
        verb = "write" if writing else "read"
        raise InputError(f"no installed format can {verb} this file", p)
    return max(candidates, key=lambda f: f.priority)


def demo_generator(name: str) -> Callable:
    return REGISTRY.get("demo", name)


def propagation_method(name: str, options=None):
    """An instance of method ``name`` with ``options`` (a dict, or ``key=value`` strings)."""
    cls = REGISTRY.get("method", name)
    if options is None:
        return cls()
    if isinstance(options, dict):
        return cls(**options)
    return cls.from_strings(list(options))
