"""The built-in plugins of appedit-viz, one subpackage per plugin kind.

``brdf/`` holds one file per BRDF model, ``formats/`` one per dataset format,
``demos/`` one per demo generator. Each is registered in ``pyproject.toml``
through the same entry points a third-party package uses; the application
never imports these modules by name.
"""
