"""Moved: slameval.scoring.dynamic_scores (this alias warns DeprecationWarning)."""

from slameval.moved import forward

__getattr__ = forward(__name__, "slameval.scoring.dynamic_scores")
