"""Numba kernels: no Python objects, no allocation in hot loops, status codes not exceptions."""
