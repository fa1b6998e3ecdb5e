"""The Logic of the analysis tools (no Qt, no VTK): what the analysis views show.

Embedding coordinates, graph inspection and statistics, selection geometry,
influence display values, time/frame state and the typed parameters saved
with a session. The widgets in ``appedit_viz.qt.analysis`` only bind to these.
"""
