"""Built-in demo materials: procedural stand-ins of the paper's datasets."""
