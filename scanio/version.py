"""The installed distribution's version (slameval's, which ships scanio, simtown, dslr and configtree too),
as its metadata records it from pyproject.toml: one source, read by every package that names it. A leaf."""

from importlib import metadata

try:
    __version__ = metadata.version("slameval")
except metadata.PackageNotFoundError:  # a checkout run from its folder, not installed
    __version__ = "0+unknown"
