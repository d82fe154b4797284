"""Old module paths kept working: a module that moved leaves an alias behind that warns (DeprecationWarning)
once, on import, and hands every name on to where it lives now."""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from typing import Any


def forward(old: str, *new: str) -> Callable[[str], Any]:
    """The module `__getattr__` of the alias `old`: a name is looked up in the modules `new`, in order.
    Warns that `old` is deprecated, naming `new`, when the alias is imported (it calls this then)."""
    # stacklevel 3: the line importing the alias (the import machinery's frames are skipped)
    warnings.warn(f"{old} moved to {', '.join(new)}; import from there", DeprecationWarning, stacklevel=3)
    modules = [importlib.import_module(name) for name in new]

    def __getattr__(name: str) -> Any:
        for module in modules:
            if hasattr(module, name):
                return getattr(module, name)
        raise AttributeError(f"module {old!r} has no attribute {name!r}")

    return __getattr__
