"""Deprecated alias: slameval.plots moved to slameval.figures.plots."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.figures.plots")
