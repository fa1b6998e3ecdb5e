"""Benchmarks anyone can rerun: each module prints its table (``python -m benchmarks.NAME``)."""
