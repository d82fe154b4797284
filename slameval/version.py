"""slameval's version (scanio.version: the distribution's metadata): a leaf, so that any layer can name it
without importing the package face."""

from scanio.version import __version__

__all__ = ["__version__"]
