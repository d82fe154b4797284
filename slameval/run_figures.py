"""Deprecated alias: slameval.run_figures moved to slameval.figures.run_figures."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.figures.run_figures")
