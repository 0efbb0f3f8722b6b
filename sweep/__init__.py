"""MPI parameter sweeps of the solver: E / B / restitution grids into one resumable HDF5 file.

>>> import sweep
>>> frame = sweep.load("results.h5")   # doctest: +SKIP
"""

from .frame import load, positions
from .grid import SweepError, load_sweep

__all__ = ["SweepError", "load", "load_sweep", "positions"]
