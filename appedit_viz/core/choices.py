"""The names a user chooses from for each setting, and their defaults.

This module imports nothing, so the command line builds its parser (choices
and help texts) without loading numpy, scipy or the core's kernels; the core
modules that implement each setting import their names from here.
"""

from __future__ import annotations

AUTO_SOLVER = "auto"  # core.solvers.adaptive
SOLVERS = ("multigrid", "pyamg", "jacobi", "direct", AUTO_SOLVER)  # core.solvers
DEFAULT_SOLVER = "multigrid"  # the application's: a stroke reuses the multigrid
ONE_SHOT_SOLVER = AUTO_SOLVER  # a batch run solves once: no set-up it does not need
DEFAULT_TOL = 1e-8  # relative residual of a solve (core.solvers.pcg)
KNN_BACKENDS = ("auto", "exact", "approx", "pynndescent")  # core.knn
TRANSFORMS = ("linear", "sqrt")  # core.features
DEFAULT_TRANSFORM = "linear"  # the paper's distance (Sec. 4)
DEFAULT_TOLERANCE = 1e-3  # appearance reduction, feature units (core.reduction)
