"""Old module paths kept as thin aliases of the modules that now hold their names, warning on import."""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from typing import Any


def moved_module(old: str, *new: str) -> Callable[[str], Any]:
    """Warn (DeprecationWarning, at the importer's line) that module `old` moved to the modules `new`, and
    return the `__getattr__` that finds each old name in the first of them that has it."""
    warnings.warn(f"{old} is deprecated: import from {', '.join(new)}", DeprecationWarning, stacklevel=3)
    modules = [importlib.import_module(name) for name in new]

    def attribute(name: str) -> Any:
        for module in modules:
            if hasattr(module, name):
                return getattr(module, name)
        raise AttributeError(f"module {old!r} has no attribute {name!r}")

    return attribute
