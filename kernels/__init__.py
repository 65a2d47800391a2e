"""Taichi CPU kernels of dtapp, with thin typed wrappers (installed as ``dtapp.kernels``).

Nothing here imports the rest of dtapp: plain numpy arrays go in, plain arrays come out.
Taichi itself is imported and initialised lazily, by :mod:`dtapp.kernels.runtime` only.
"""
