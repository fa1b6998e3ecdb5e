"""Turning a material, a light and a camera into colours (numpy), and VTK actors. No Qt."""
