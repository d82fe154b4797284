"""Moved: slameval.scoring.dynamic_scores (this alias warns DeprecationWarning)."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.scoring.dynamic_scores")
