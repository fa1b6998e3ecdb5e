"""The BRDF model interface every reflectance plugin implements.

A model declares a parameter schema (names, groups, valid ranges, defaults,
units) and evaluates ``rho(params, wi, wo)`` vectorised over samples and
directions. Directions are unit vectors in each sample's local shading frame
(z is the normal). Propagation never looks inside a model: it only needs
``evaluate`` for features and the schema for edits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from appedit_viz.core.errors import InputError

if TYPE_CHECKING:  # edits.py imports this module
    from appedit_viz.core.edits import Operation


@dataclass(frozen=True)
class ParamSpec:
    """One scalar BRDF parameter: its valid range, default and unit."""

    name: str
    group: str
    low: float
    high: float
    default: float
    unit: str = ""
    doc: str = ""

    def __post_init__(self) -> None:
        if not self.low <= self.default <= self.high:
            raise ValueError(
                f"{self.name}: default {self.default} outside [{self.low}, {self.high}]"
            )


def column_extremes(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) of each column of (N, P) ``values`` (NaN where a column holds one).

    Reducing a narrow array over its rows runs one short inner loop per row, so
    whole groups of rows are reduced as one wide row first.
    """
    values = np.ascontiguousarray(values)
    n, p = values.shape
    k = max(1, 512 // max(p, 1))
    m = n - n % k
    parts = [values[m:]] if m < n else []
    if m:
        wide = values[:m].reshape(m // k, k * p)
        parts += [wide.min(axis=0).reshape(k, p), wide.max(axis=0).reshape(k, p)]
    stacked = np.vstack(parts)
    return stacked.min(axis=0), stacked.max(axis=0)


class BRDFModel:
    """Base class of BRDF plugins.

    Subclasses set ``name`` and implement ``parameters`` and ``evaluate``.
    ``interactive`` is False for models that the viewer cannot shade
    (their edits are applied off-line). The optional hooks below
    (``for_param_names``, ``edit_operations``, ``sample_valid``) have working
    defaults; override them when the model has more to offer.
    """

    name: str = ""
    description: str = ""
    interactive: bool = True

    # -- schema ---------------------------------------------------------------
    def parameters(self) -> tuple[ParamSpec, ...]:
        raise NotImplementedError

    @classmethod
    def for_param_names(cls, names: Sequence[str]) -> BRDFModel:
        """The instance of this model whose schema has exactly ``names``.

        Models with a variable layout (several lobes, curve resolutions)
        override this; the default has a single layout.
        """
        model = cls()
        expected = model.param_names
        if tuple(names) != expected:
            raise InputError(
                f"param_names {list(names)} do not match model '{cls.name}', "
                f"which expects {list(expected)}"
            )
        return model

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters())

    @property
    def n_params(self) -> int:
        return len(self.parameters())

    @property
    def groups(self) -> dict[str, tuple[int, ...]]:
        """Group name -> column indices, in schema order."""
        out: dict[str, list[int]] = {}
        for i, p in enumerate(self.parameters()):
            out.setdefault(p.group, []).append(i)
        return {k: tuple(v) for k, v in out.items()}

    @property
    def lows(self) -> np.ndarray:
        return np.array([p.low for p in self.parameters()], dtype=np.float64)

    @property
    def highs(self) -> np.ndarray:
        return np.array([p.high for p in self.parameters()], dtype=np.float64)

    @property
    def defaults(self) -> np.ndarray:
        return np.array([p.default for p in self.parameters()], dtype=np.float64)

    def columns(self, key: str) -> tuple[int, ...]:
        """Columns addressed by a parameter name or a group name."""
        names = self.param_names
        if key in names:
            return (names.index(key),)
        groups = self.groups
        if key in groups:
            return groups[key]
        raise KeyError(key)

    def check_params(self, params: np.ndarray) -> str | None:
        """A one-line description of the first invalid value, or None."""
        params = np.asarray(params)
        if params.ndim != 2 or params.shape[1] != self.n_params:
            return f"params has shape {params.shape}, expected (N, {self.n_params})"
        tol = 1e-9 * np.maximum(1.0, np.abs(self.highs))
        if len(params):  # column extremes first: valid data needs no (N, P) masks
            lo, hi = column_extremes(params)
            if (np.isfinite(lo).all() and np.isfinite(hi).all() and np.all(lo >= self.lows - tol)
                    and np.all(hi <= self.highs + tol)):
                return None
        bad = ~np.isfinite(params)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            return f"non-finite value in parameter '{self.param_names[j]}' of sample {i}"
        low_bad = params < self.lows - tol
        high_bad = params > self.highs + tol
        if low_bad.any() or high_bad.any():
            i, j = np.argwhere(low_bad | high_bad)[0]
            p = self.parameters()[j]
            return (
                f"parameter '{p.name}' of sample {i} is {params[i, j]:g}, "
                f"outside its valid range [{p.low:g}, {p.high:g}]"
            )
        return None

    def clamp(self, params: np.ndarray) -> np.ndarray:
        return np.clip(params, self.lows, self.highs)

    # -- optional hooks -----------------------------------------------------------
    def edit_operations(self) -> Sequence[Operation]:
        """Edit operations this model adds to the base ``scale`` and ``offset``.

        Hue, glossiness and the like only make sense for some parameter
        layouts, so a model offers them itself. Default: none.
        """
        return ()

    def sample_valid(self, rng: np.random.Generator, n: int) -> np.ndarray | None:
        """``n`` random physically valid parameter rows (directional albedo <= 1), (n, P).

        Only the model knows which parts of its ranges conserve energy; the
        conformance kit checks the albedo on these draws. Default: None (the
        model offers no such draws, and the kit skips the energy check).
        """
        return None

    # -- evaluation -------------------------------------------------------------
    def evaluate(self, params: np.ndarray, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
        """rho for each sample and direction pair, RGB, shape (N, S, 3).

        ``params`` is (N, P); ``wi`` and ``wo`` are unit vectors of shape
        (S, 3) shared by all samples, or (N, S, 3) per sample. Values are
        non-negative; directions below the surface give 0.
        """
        raise NotImplementedError

    def feature_rows(self, params: np.ndarray, wi: np.ndarray, wo: np.ndarray,
                     root: bool, out: np.ndarray) -> bool:
        """Optional fast path of the features' raw rows (Eq. 1): fill ``out`` (N, 3S)
        with ``max(rho, 0) * sqrt(cos theta_i)`` (``root``: ``sqrt(max(rho, 0) *
        cos theta_i)``) per pair and channel, for directions ``wi``, ``wo`` (S, 3)
        shared by all samples, and return True. It must equal what ``evaluate``
        gives within float rounding (``evaluate`` stays the reference; a model's
        tests compare the two). Default: False, the features then use ``evaluate``.
        """
        return False

    def __repr__(self) -> str:
        return f"<{type(self).__name__} '{self.name}' {self.n_params} params>"


def local_cosines(wi: np.ndarray, wo: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """cos(theta_i), cos(theta_o) and the unit half vector, broadcast to (..., S).

    The length by ``einsum``: ``np.linalg.norm`` over a last axis of 3 costs
    several times the arithmetic.
    """
    h = wi + wo
    length = np.sqrt(np.einsum("...k,...k->...", h, h))[..., None]
    h /= np.maximum(length, 1e-12)
    return wi[..., 2], wo[..., 2], h
