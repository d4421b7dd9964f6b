"""Benchmarks of prps against the usual SymPy route and PyDy (``make bench``)."""
