"""Moved: simtown.dynamism (this alias warns DeprecationWarning)."""

from slameval.moved import forward

__getattr__ = forward(__name__, "simtown.dynamism")
