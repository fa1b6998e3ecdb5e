"""The start settings the interactive solve was tuned over, compared on the added stroke.

Each setting is applied to the Propagator's ``LaplacianMultigrid`` through its
public start attributes, and the first two CG iterations after a stroke are
scored: their error and when they arrive (what the first preview costs).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from appedit_viz.core.propagation import Propagator
from appedit_viz.core.solvers import LaplacianMultigrid
from appedit_viz.core.solvers.interactive import (
    COARSE_START_STEPS,
    COLD_START_STEPS,
    START_OMEGA,
    START_SWEEPS,
)
from appedit_viz.core.system import build_system
from benchmarks.timing import PREVIEW_ERROR, VISUAL_ERROR, Samples, Timeline

STROKES_PER_SETTING = 2


@dataclass(frozen=True)
class StartSetting:
    """How a solve starts: the coarse-corrected start (or not) and its parameters."""

    label: str
    cycle_sweeps: int = 1  # sweeps of the coarse V-cycles
    corrected: bool = True  # False: CG from the warm start itself
    sweeps: int = START_SWEEPS  # damped Jacobi sweeps on the fine level after the correction
    steps: int = COARSE_START_STEPS  # CG steps on level 1 from a warm start
    cold_steps: int = COLD_START_STEPS  # and from 0
    omega: float = START_OMEGA

    def apply(self, mg: LaplacianMultigrid) -> None:
        mg.sweeps, mg.coarse_start = self.cycle_sweeps, self.corrected
        mg.start_sweeps, mg.start_steps = self.sweeps, self.steps
        mg.cold_start_steps, mg.start_omega = self.cold_steps, self.omega

    @classmethod
    def of(cls, mg: LaplacianMultigrid) -> StartSetting:
        """The setting ``mg`` has now (to restore it afterwards)."""
        return cls("current", mg.sweeps, mg.coarse_start, mg.start_sweeps, mg.start_steps,
                   mg.cold_start_steps, mg.start_omega)


START_SETTINGS: tuple[StartSetting, ...] = (
    StartSetting("default"),
    StartSetting("no corrected start", corrected=False),
    StartSetting("no fine sweep after the correction", sweeps=0),
    StartSetting("4 coarse CG steps", steps=4),
    StartSetting("2 fine sweeps, 3 coarse CG steps", sweeps=2, steps=3),
    StartSetting("V(2,2) coarse cycles", cycle_sweeps=2),
    StartSetting("V(2,2) coarse cycles, 2 fine sweeps, 3 coarse CG steps", cycle_sweeps=2,
                 sweeps=2, steps=3),
)


def run_start_settings(s: Samples, prop: Propagator, cons, more, added_ref: np.ndarray
                       ) -> None:
    """The added stroke under each of ``START_SETTINGS``: the error after CG iterations 1
    and 2 and the time of each; ``added_ref``: the converged (C, N) influences of ``more``."""
    mg = prop.multigrid()
    kept = build_system(prop.graph(), [c.samples for c in more]).kept
    saved = StartSetting.of(mg)
    try:
        for i, setting in enumerate(START_SETTINGS):
            setting.apply(mg)
            for _ in range(STROKES_PER_SETTING):
                prop.influence(cons, warm_start=False)  # the stroke set before the new dab
                line = Timeline(added_ref[:, kept].T)
                line.t0 = time.perf_counter()
                prop.influence(more, preview=line, warm_start=True)
                points = line.points
                for it in (1, 2):
                    t, e = points[it - 1] if len(points) >= it else (np.inf, np.inf)
                    s.add(f"start.{i}.t{it}", t)
                    s.add(f"start.{i}.e{it}", e)
                s.add(f"start.{i}.preview", line.time_to(PREVIEW_ERROR))
                s.add(f"start.{i}.visual", line.time_to(VISUAL_ERROR))
    finally:
        saved.apply(mg)
