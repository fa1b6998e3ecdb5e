"""``appwand``: the paper's method, through the Propagator's own solve.

Graph, solver and tolerance come from the Propagator's ``PropagationSettings``
(the CLI's graph and solver flags); its one option chooses whether the solve
starts from the last one (the editor's warm start, on by default) or from
zero. Its influences are exactly those of ``Propagator.influence``.
"""

from __future__ import annotations

from appedit_viz.core.methods.base import Option, PropagationMethod


class AppWandMethod(PropagationMethod):
    name = "appwand"
    summary = ("Pellacini & Lawrence 2007: sparse appearance graph (kNN in feature space), "
               "one SPD solve per constraint")
    options = (
        Option("warm_start", int, 1, "1: start from the last solve's influences (as the "
               "editor does); 0: from zero (a cold timing)", 0, 1),
    )
    # (W + L) sum_c u_c = W 1 = (W + L) 1, so the influences add up to one in every
    # graph component with paint, to the solver's tolerance.
    sums_to_one = True
    single_threaded = False  # the Propagator sets its own thread limits

    def prepare(self, propagator, progress=None):
        """The graph and the solver's multigrid: per dataset, before the first stroke."""
        propagator.prepare(progress)

    def _values(self, propagator, constraints, progress):
        inf = propagator.influence(constraints, progress=progress,
                                   warm_start=bool(self.settings["warm_start"]))
        result = inf.result
        details = {
            "iterations": [int(i) for i in result.iterations],
            "relative_residuals": [float(r) for r in result.residuals],
            "converged": bool(result.converged),
            "solver": propagator.settings.solver,
            "unchanged_samples": int(inf.system.unconstrained_samples),
        }
        return inf.values, details, inf
