"""Deprecated alias: slameval.executors moved to slameval.grids.executors."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.grids.executors")
