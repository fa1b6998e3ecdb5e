"""The analysis views (issue 5): influence, embedding, graph inspection, graph panel, time.

``install_analysis_docks`` (docks.py) creates them on a main window; every
view listens to the one document, its selection and the shared inspection
state held by ``AnalysisContext``; no view calls another.
"""
