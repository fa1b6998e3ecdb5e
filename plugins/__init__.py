"""The built-in plugins of appedit-viz (installed as ``appedit_builtins``).

One file per BRDF model, one per format, one per demo generator; each is
registered in ``pyproject.toml`` through the same entry points a third-party
package uses.
"""
