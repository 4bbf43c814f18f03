"""Benchmarks (``python -m asapcore.bench``): the solver's and the renderer's."""
