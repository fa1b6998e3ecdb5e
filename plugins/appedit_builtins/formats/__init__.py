"""Built-in dataset formats: one format per file."""
