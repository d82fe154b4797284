"""Deprecated alias: slameval.run_figures moved to slameval.single_run.run_figures."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.single_run.run_figures")
