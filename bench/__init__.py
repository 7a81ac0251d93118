"""Benchmarks, run by hand (`make bench`, `python -m bench.<name>`): see docs/benchmarks.md."""
