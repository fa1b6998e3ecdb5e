"""One interface for every way of propagating painted constraints (paper Sec. 7).

A method takes the constraints and a ``Propagator`` (which owns the dataset
and caches its features, so every method compares on the same appearance
vectors) and returns ``MethodInfluence``: a (C, N) array with the same
meaning and layout as ``Influence.values``, so the views, the edit
(``Propagator.apply``) and every export work unchanged whatever the method.

Settings are declared as ``Option`` rows and validated strictly (type and
range) when the method is made, so a bad value fails before any work.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from appedit_viz.core.edits import Constraint
from appedit_viz.core.errors import InputError
from appedit_viz.core.progress import Progress, as_progress

if TYPE_CHECKING:
    from appedit_viz.core.propagation import Influence, Propagator


@dataclass(frozen=True)
class Option:
    """One setting of a method: its type, default and valid closed range."""

    name: str
    kind: type  # int, float or str
    default: Any
    help: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()

    def check(self, value: Any, owner: str) -> Any:
        label = f"method '{owner}': option '{self.name}'"
        if self.kind is int:
            ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
        elif self.kind is float:
            ok = isinstance(value, int | float | np.number) and not isinstance(value, bool)
        else:
            ok = isinstance(value, str)
        if not ok:
            raise InputError(f"{label} must be {_kind_name(self.kind)}, got {value!r}")
        value = self.kind(value)
        if self.kind is float and not np.isfinite(value):
            raise InputError(f"{label} must be finite, got {value!r}")
        if self.choices and value not in self.choices:
            raise InputError(f"{label} must be one of {', '.join(self.choices)}, got {value!r}")
        if (self.low is not None and value < self.low) or (
                self.high is not None and value > self.high):
            raise InputError(f"{label} must be in [{_fmt(self.low)}, {_fmt(self.high)}], "
                             f"got {value!r}")
        return value

    def parse(self, text: str, owner: str) -> Any:
        """A command-line string -> a value of the option's type (then ``check``)."""
        try:
            value = self.kind(text) if self.kind is not int else int(text, 10)
        except ValueError:
            raise InputError(f"method '{owner}': option '{self.name}' must be "
                             f"{_kind_name(self.kind)}, got {text!r}") from None
        return self.check(value, owner)


def _kind_name(kind: type) -> str:
    return {int: "an integer", float: "a number", str: "a string"}[kind]


def _fmt(bound: float | None) -> str:
    return "inf" if bound is None else f"{bound:g}"


@dataclass
class MethodInfluence:
    """Influence functions of all constraints over all samples, from one method.

    ``values`` is (C, N) float64 in [0, 1], like ``Influence.values``;
    ``native`` is the Propagator's own ``Influence`` for ``appwand`` (its
    system and residuals), None for the other methods.
    """

    values: np.ndarray
    names: list[str]
    method: str
    settings: dict[str, Any]
    seconds: float
    details: dict[str, Any] = field(default_factory=dict)
    native: Influence | None = None

    def assignment(self) -> np.ndarray:
        """Each sample's strongest constraint, -1 where no constraint reaches it."""
        best = np.argmax(self.values, axis=0)
        best[self.values.max(axis=0) <= 0.0] = -1
        return best


class PropagationMethod:
    """Constraints + dataset features -> (C, N) influence functions.

    Subclasses set ``name``, ``summary``, ``options`` and ``sums_to_one``
    (whether the influences of all constraints add up to one at every sample
    the method reaches), and implement ``_values``.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    options: ClassVar[tuple[Option, ...]] = ()
    sums_to_one: ClassVar[bool] = False
    # Library thread pools (OpenMP, BLAS) limited to one thread while the method runs:
    # pool threads spinning for work take the cores a small, busy machine needs.
    # AppWand manages its own threads (core/threads.py) and sets this False.
    single_threaded: ClassVar[bool] = True

    def __init__(self, **settings: Any):
        known = {o.name: o for o in self.options}
        unknown = sorted(set(settings) - set(known))
        if unknown:
            names = ", ".join(known) or "none"
            raise InputError(f"method '{self.name}' has no option '{unknown[0]}' "
                             f"(options: {names})")
        self.settings = {o.name: o.check(settings.get(o.name, o.default), self.name)
                         for o in self.options}

    @classmethod
    def from_strings(cls, pairs: Sequence[str]) -> PropagationMethod:
        """Settings from ``key=value`` strings (the CLI's ``--method-option``)."""
        known = {o.name: o for o in cls.options}
        settings: dict[str, Any] = {}
        for pair in pairs:
            key, sep, text = pair.partition("=")
            key = key.strip()
            if not sep or not key:
                raise InputError(f"method option must be key=value, got {pair!r}")
            if key not in known:
                names = ", ".join(known) or "none"
                raise InputError(f"method '{cls.name}' has no option '{key}' (options: {names})")
            settings[key] = known[key].parse(text.strip(), cls.name)
        return cls(**settings)

    def check(self, n_samples: int, constraints: Sequence[Constraint]) -> None:
        """Data-dependent checks (e.g. more Nystrom samples than samples); raises InputError."""
        if not constraints:
            raise InputError(f"method '{self.name}' needs at least one constraint")
        for con in constraints:
            if len(con.samples) == 0:
                raise InputError(f"constraint '{con.name}' has no painted samples")
            if con.samples.min() < 0 or con.samples.max() >= n_samples:
                raise InputError(f"constraint '{con.name}' has sample indices outside "
                                 f"[0, {n_samples - 1}]")

    def prepare(self, propagator: Propagator, progress: Progress | None = None) -> None:
        """Work that depends on the data only, not on the strokes (none by default)."""

    def influence(self, propagator: Propagator, constraints: Sequence[Constraint],
                  progress: Progress | None = None) -> MethodInfluence:
        """The influence functions of ``constraints`` on ``propagator``'s dataset."""
        prog = as_progress(progress)
        self.check(propagator.dataset.n_samples, constraints)
        propagator.features(prog)  # shared by every method, not part of the method's time
        t0 = time.perf_counter()
        with _thread_limit(self.single_threaded):
            values, details, native = self._values(propagator, list(constraints), prog)
        seconds = time.perf_counter() - t0
        values = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
        return MethodInfluence(values, [c.name for c in constraints], self.name,
                               dict(self.settings), seconds, details, native)

    def _values(self, propagator: Propagator, constraints: list[Constraint],
                progress) -> tuple[np.ndarray, dict, Influence | None]:
        raise NotImplementedError


def _thread_limit(single: bool):
    if not single:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: without it, only speed is lost
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def stroke_means(vectors: np.ndarray, constraints: Sequence[Constraint]) -> np.ndarray:
    """(C, D) mean of the vectors under each constraint's strokes (the clusters' seeds)."""
    return np.stack([np.asarray(vectors[c.samples], dtype=np.float64).mean(axis=0)
                     for c in constraints])


def describe_options(options: Mapping[str, Option] | Sequence[Option]) -> list[str]:
    """One line per option, for help texts and docs."""
    rows = options.values() if isinstance(options, Mapping) else options
    out = []
    for o in rows:
        rng = f" in [{_fmt(o.low)}, {_fmt(o.high)}]" if o.low is not None else ""
        choice = f" ({'|'.join(o.choices)})" if o.choices else ""
        out.append(f"{o.name}={o.default!r}{choice}{rng}: {o.help}")
    return out
