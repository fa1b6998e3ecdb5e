"""Typed parameters of each analysis tool (3D Slicer's parameter node idea).

Each tool's widget binds to one of these dataclasses; together they are the
``analysis`` part of a session's view state and of a layout's per-view
settings, stored as JSON. Unknown keys and bad values are errors, so a typo
in a layout file is reported instead of silently ignored.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from appedit_viz.analysis.embedding import METHODS
from appedit_viz.analysis.influence import COLORMAPS
from appedit_viz.core.graph import TRANSFERS
from appedit_viz.core.solvers import DEFAULT_SOLVER, solver_name

COLOUR_BY = ("constraint", "influence", "rendered", "frame", "component")


@dataclass
class InfluenceParams:
    mode: str = "selected"  # "selected": one constraint; "all": largest influence
    colormap: str = "viridis"
    vmin: float = 0.0
    vmax: float = 1.0
    camera_link: bool = True

    def check(self) -> None:
        _one_of("mode", self.mode, ("selected", "all"))
        _one_of("colormap", self.colormap, COLORMAPS)
        if not float(self.vmax) > float(self.vmin):
            raise ValueError(f"vmax must exceed vmin, got [{self.vmin}, {self.vmax}]")


@dataclass
class EmbeddingParams:
    method: str = "pca"
    axes: list[int] = field(default_factory=lambda: [0, 1, 2])
    dims: int = 2
    colour_by: str = "constraint"
    colormap: str = "viridis"
    point_size: int = 2

    def check(self) -> None:
        _one_of("method", self.method, METHODS)
        _one_of("colour_by", self.colour_by, COLOUR_BY)
        _one_of("colormap", self.colormap, COLORMAPS)
        if self.dims not in (2, 3):
            raise ValueError(f"dims must be 2 or 3, got {self.dims}")
        if len(self.axes) != 3 or any(int(a) < 0 for a in self.axes):
            raise ValueError(f"axes must be 3 non-negative indices, got {self.axes}")
        if not 1 <= self.point_size <= 8:
            raise ValueError(f"point_size must be in [1, 8], got {self.point_size}")


@dataclass
class GraphParams:
    alpha: float = 0.0
    neighbors: int = 10
    transfer: str = "gaussian"
    solver: str = DEFAULT_SOLVER

    def check(self) -> None:
        """Checks the values; an older solver name is replaced by its current one."""
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")
        if not 1 <= self.neighbors <= 200:
            raise ValueError(f"neighbors must be in [1, 200], got {self.neighbors}")
        _one_of("transfer", self.transfer, TRANSFERS)
        self.solver = solver_name(self.solver)


@dataclass
class TimeParams:
    fps: float = 4.0
    loop: bool = True

    def check(self) -> None:
        if not 0.1 <= self.fps <= 120:
            raise ValueError(f"fps must be in [0.1, 120], got {self.fps}")


@dataclass
class CompareParams:
    """The compare view: which methods its panes show, and whose edit the model view shows."""

    methods: str = "appwand,kmeans"  # comma-separated, 2 to 4 registered methods
    model: str = "appwand"  # the method whose influences drive the model view's edit

    def method_list(self) -> list[str]:
        return [m.strip() for m in self.methods.split(",") if m.strip()]

    def check(self) -> None:
        from appedit_viz.plugins import REGISTRY

        known = REGISTRY.names("method")
        names = self.method_list()
        if not 2 <= len(names) <= 4:
            raise ValueError(f"methods must name 2 to 4 methods, got '{self.methods}'")
        for name in [*names, self.model]:
            _one_of("method", name, known)


@dataclass
class AnalysisParams:
    """All tools' parameters; ``to_json`` / ``from_json`` round-trip exactly."""

    influence: InfluenceParams = field(default_factory=InfluenceParams)
    embedding: EmbeddingParams = field(default_factory=EmbeddingParams)
    graph: GraphParams = field(default_factory=GraphParams)
    time: TimeParams = field(default_factory=TimeParams)
    compare: CompareParams = field(default_factory=CompareParams)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> AnalysisParams:
        """Parameters from JSON; missing keys keep defaults, unknown keys raise ValueError."""
        if not isinstance(data, dict):
            raise ValueError("analysis settings must be a JSON object")
        out = cls()
        _assign(out, data, "analysis")
        return out

    def merged(self, data: dict) -> AnalysisParams:
        """A copy with ``data`` (a partial JSON dict) applied on top."""
        out = AnalysisParams.from_json(self.to_json())
        _assign(out, data, "analysis")
        return out


def _assign(target, data: dict, where: str) -> None:
    known = {f.name: f for f in fields(target)}
    for key, value in data.items():
        if key not in known:
            raise ValueError(f"unknown key '{key}' in {where} (known: {', '.join(known)})")
        current = getattr(target, key)
        if hasattr(current, "check"):
            if not isinstance(value, dict):
                raise ValueError(f"'{where}.{key}' must be an object")
            _assign(current, value, f"{where}.{key}")
        else:
            setattr(target, key, _coerce(current, value, f"{where}.{key}"))
    if hasattr(target, "check"):
        target.check()


def _coerce(current, value, where: str):
    try:
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(current, int):
            return int(value)
        if isinstance(current, float):
            return float(value)
        if isinstance(current, list):
            return [int(v) for v in value]
        return str(value)
    except (TypeError, ValueError):
        raise ValueError(f"bad value {value!r} for '{where}'") from None


def _one_of(name: str, value: str, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(allowed)}, got '{value}'")
