"""Deprecated alias: slameval.paired_stats moved to slameval.grids.paired_stats."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.grids.paired_stats")
