"""Propagation methods behind one interface (the paper's Sec. 7 comparisons).

``PropagationMethod`` (``base.py``) maps constraints and a ``Propagator``'s
dataset to (C, N) influences, the layout of ``Influence.values``. The
built-in methods are part of the core's offering: they are registered by
this package's own distribution under the ``appedit_viz.methods`` entry-point
group (``pyproject.toml``), the group a third-party method uses too;
``appedit_viz.plugins.propagation_method`` looks them up by name.
"""

from appedit_viz.core.methods.base import MethodInfluence, Option, PropagationMethod

__all__ = ["MethodInfluence", "Option", "PropagationMethod"]
