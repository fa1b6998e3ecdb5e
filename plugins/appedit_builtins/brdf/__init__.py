"""Built-in BRDF models: one model per file, its parameter table at the top."""
