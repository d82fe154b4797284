"""The installed package's version, as its metadata records it: one source (pyproject.toml), read here by
every module that names it. A leaf module: it imports nothing of slameval."""

from __future__ import annotations

import importlib.metadata

try:
    __version__ = importlib.metadata.version("slameval")
except importlib.metadata.PackageNotFoundError:  # a checkout on sys.path that was never installed
    __version__ = "0+unknown"
