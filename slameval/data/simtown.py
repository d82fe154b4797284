"""Moved: simtown.catalogue, simtown.drive and simtown.generator (this alias warns DeprecationWarning)."""

from slameval.moved import forward

__getattr__ = forward(__name__, "simtown.catalogue", "simtown.drive", "simtown.generator")
