"""The Qt application: main window, docks, views, panels and workers."""
