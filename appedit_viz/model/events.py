"""A tiny callback-based event system, so the model can be observed without Qt."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

from appedit_viz.model.tracing import TRACE, callable_name


class Signal:
    """A list of callbacks called in connection order on ``emit``.

    ``blocked()`` suspends emission (napari's EventBlocker); the last
    suppressed call is re-emitted once when the block ends, so a batch of
    changes produces a single notification.
    """

    def __init__(self, name: str = "") -> None:
        self.name = name
        self._callbacks: list[Callable[..., Any]] = []
        self._block_depth = 0
        self._pending: tuple[tuple, dict] | None = None

    def connect(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        if callback not in self._callbacks:
            self._callbacks.append(callback)
        return callback

    def disconnect(self, callback: Callable[..., Any] | None = None) -> None:
        if callback is None:
            self._callbacks.clear()
        elif callback in self._callbacks:
            self._callbacks.remove(callback)

    def emit(self, *args: Any, **kwargs: Any) -> None:
        if self._block_depth:
            self._pending = (args, kwargs)
            return
        if not TRACE.enabled:
            for cb in list(self._callbacks):
                cb(*args, **kwargs)
            return
        for cb in list(self._callbacks):
            TRACE.call(lambda cb=cb: f"{self.name} -> {callable_name(cb)}", cb, *args, **kwargs)

    @contextlib.contextmanager
    def blocked(self, replay: bool = True) -> Iterator[None]:
        self._block_depth += 1
        try:
            yield
        finally:
            self._block_depth -= 1
            if not self._block_depth and self._pending is not None:
                args, kwargs = self._pending
                self._pending = None
                if replay:
                    self.emit(*args, **kwargs)

    def __len__(self) -> int:
        return len(self._callbacks)
