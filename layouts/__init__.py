"""The window layouts shipped with the application, as package data (``*.json``).

Installed as ``appedit_viz.layouts`` (see ``[tool.setuptools.package-dir]``) and
read through ``importlib.resources`` by ``appedit_viz.qt.analysis.layouts``.
"""
