"""The installed slameval's version: a leaf, so that any layer can name it without importing the package
face."""

from importlib import metadata

try:
    __version__ = metadata.version("slameval")
except metadata.PackageNotFoundError:  # a checkout run from its folder, not installed
    __version__ = "0+unknown"
