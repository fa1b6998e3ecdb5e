"""A measured material: N BRDF samples with their parameters and placement."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from appedit_viz.core.errors import InputError


@dataclass(eq=False)
class MaterialDataset:
    """N samples of one BRDF model.

    ``params`` (N, P) holds the model's parameters in ``param_names`` order;
    ``positions`` (N, 3) places each sample on the object. Time-varying data
    sets ``frame`` (N,) into ``frame_times`` (F,). Texture-like data sets
    ``grid_shape`` (rows, cols) with N = rows * cols * frames, row-major per
    frame; mesh data sets ``faces`` (F, 3) into the samples and ``uv`` (N, 2).
    ``extras`` carries any further arrays a reader found (kept on write),
    e.g. a generator's ground-truth ``labels``. ``metadata`` is what a reader
    knows about where things came from (plain JSON-like values; e.g.
    ``provenance``: one line per parameter naming its file and channel,
    ``unused_files``, ``warnings``, ``materials``), shown by ``info``.
    """

    model: str
    param_names: tuple[str, ...]
    params: np.ndarray
    positions: np.ndarray
    frame: np.ndarray | None = None
    frame_times: np.ndarray | None = None
    grid_shape: tuple[int, int] | None = None
    faces: np.ndarray | None = None
    uv: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.param_names = tuple(str(n) for n in self.param_names)
        self.params = np.asarray(self.params, dtype=np.float64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.frame is not None:
            self.frame = np.asarray(self.frame, dtype=np.int64)
        if self.frame_times is not None:
            self.frame_times = np.asarray(self.frame_times, dtype=np.float64)
        if self.grid_shape is not None:
            self.grid_shape = tuple(int(v) for v in self.grid_shape)
        if self.faces is not None:
            self.faces = np.asarray(self.faces, dtype=np.int64)
        if self.uv is not None:
            self.uv = np.asarray(self.uv, dtype=np.float64)
        self.validate()

    # -- shape ----------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        return int(self.params.shape[0])

    @property
    def n_params(self) -> int:
        return int(self.params.shape[1])

    @property
    def n_frames(self) -> int:
        return 1 if self.frame_times is None else int(len(self.frame_times))

    @property
    def is_time_varying(self) -> bool:
        return self.frame is not None and self.n_frames > 1

    def frame_samples(self, f: int) -> np.ndarray:
        """Indices of the samples of frame ``f`` (all samples if not time-varying)."""
        if self.frame is None:
            return np.arange(self.n_samples)
        return np.flatnonzero(self.frame == f)

    def sample_times(self) -> np.ndarray | None:
        """Each sample's time, or None for static data."""
        if self.frame is None or self.frame_times is None:
            return None
        return self.frame_times[self.frame]

    def with_params(self, params: np.ndarray) -> MaterialDataset:
        """A copy that differs only in its parameters (arrays are shared)."""
        return replace(self, params=params, extras=dict(self.extras))

    # -- checks ---------------------------------------------------------------
    def validate(self) -> None:
        """Raise InputError on inconsistent shapes or non-finite geometry."""
        p, x = self.params, self.positions
        if p.ndim != 2:
            raise InputError(f"params must be 2-D (N, P), got shape {p.shape}")
        n = p.shape[0]
        if n == 0:
            raise InputError("the dataset has no samples")
        if p.shape[1] != len(self.param_names):
            raise InputError(
                f"params has {p.shape[1]} columns but {len(self.param_names)} param_names"
            )
        if len(set(self.param_names)) != len(self.param_names):
            raise InputError(f"param_names has duplicates: {list(self.param_names)}")
        if x.shape != (n, 3):
            raise InputError(f"positions has shape {x.shape}, expected ({n}, 3)")
        if not np.isfinite(x).all():
            raise InputError("positions has non-finite values")
        self._validate_time(n)
        self._validate_layout(n)

    def _validate_time(self, n: int) -> None:
        if (self.frame is None) != (self.frame_times is None):
            raise InputError("'frame' and 'frame_times' must be given together")
        if self.frame is None:
            return
        if self.frame.shape != (n,):
            raise InputError(f"frame has shape {self.frame.shape}, expected ({n},)")
        t = self.frame_times
        if t.ndim != 1 or len(t) == 0 or not np.isfinite(t).all():
            raise InputError("frame_times must be a non-empty 1-D array of finite times")
        if np.any(np.diff(t) <= 0):
            raise InputError("frame_times must increase strictly")
        if self.frame.min() < 0 or self.frame.max() >= len(t):
            raise InputError(f"frame indices must lie in [0, {len(t) - 1}]")

    def _validate_layout(self, n: int) -> None:
        if self.grid_shape is not None:
            rows, cols = self.grid_shape
            if rows <= 0 or cols <= 0 or rows * cols * self.n_frames != n:
                raise InputError(
                    f"grid_shape {self.grid_shape} x {self.n_frames} frame(s) "
                    f"does not hold {n} samples"
                )
        if self.faces is not None:
            f = self.faces
            if f.ndim != 2 or f.shape[1] != 3:
                raise InputError(f"faces has shape {f.shape}, expected (F, 3)")
            if f.size and (f.min() < 0 or f.max() >= n):
                raise InputError(f"faces index samples outside [0, {n - 1}]")
        if self.uv is not None and (self.uv.shape != (n, 2) or not np.isfinite(self.uv).all()):
            raise InputError(f"uv must be finite with shape ({n}, 2), got {self.uv.shape}")
