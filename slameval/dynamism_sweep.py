"""Deprecated alias: slameval.dynamism_sweep moved to slameval.grids.dynamism_sweep."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.grids.dynamism_sweep")
