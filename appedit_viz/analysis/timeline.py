"""Frame state of time-varying data: the current frame, play/pause, step, loop.

The views show ``dataset.frame_samples(frame)``; painting on one frame thus
constrains only that frame's samples, while the graph (Eq. 5, alpha > 0 adds
time) joins frames, so propagation reaches every frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appedit_viz.core.dataset import MaterialDataset


@dataclass
class Timeline:
    n_frames: int
    frame: int = 0
    playing: bool = False
    fps: float = 4.0
    loop: bool = True

    def __post_init__(self) -> None:
        if self.n_frames < 1:
            raise ValueError("a timeline needs at least one frame")
        self.frame = self.clamp(self.frame)
        self.set_fps(self.fps)

    def clamp(self, frame: int) -> int:
        return int(min(max(int(frame), 0), self.n_frames - 1))

    def set_fps(self, fps: float) -> None:
        if not 0.1 <= fps <= 120:
            raise ValueError(f"fps must be in [0.1, 120], got {fps}")
        self.fps = float(fps)

    @property
    def interval_ms(self) -> int:
        return max(1, int(round(1000.0 / self.fps)))

    def step(self, delta: int = 1) -> int:
        """Move by ``delta`` frames (wrapping if looping); returns the new frame."""
        target = self.frame + int(delta)
        if self.loop:
            target %= self.n_frames
        self.frame = self.clamp(target)
        return self.frame

    def tick(self) -> int:
        """One playback step; stops at the last frame unless looping."""
        if not self.playing:
            return self.frame
        if not self.loop and self.frame >= self.n_frames - 1:
            self.playing = False
            return self.frame
        return self.step(1)

    def toggle(self) -> bool:
        if self.n_frames > 1:
            self.playing = not self.playing
        return self.playing


def timeline_for(dataset: MaterialDataset) -> Timeline:
    return Timeline(dataset.n_frames)


def frame_mask(dataset: MaterialDataset, frame: int) -> np.ndarray:
    out = np.zeros(dataset.n_samples, dtype=bool)
    out[dataset.frame_samples(frame)] = True
    return out


def frame_label(dataset: MaterialDataset, frame: int) -> str:
    if dataset.frame_times is None:
        return "static"
    return f"frame {frame + 1}/{dataset.n_frames}  t = {dataset.frame_times[frame]:.3g}"
