"""Benchmarks that run the application end to end, each with an in-process baseline."""
