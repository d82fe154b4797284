"""Moved: slameval.single_run.trajectory_files (this alias warns DeprecationWarning)."""

from slameval.moved import forward

__getattr__ = forward(__name__, "slameval.single_run.trajectory_files")
