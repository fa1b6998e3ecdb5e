"""appedit-viz: appearance-driven editing of measured materials."""

__version__ = "0.1.0"
