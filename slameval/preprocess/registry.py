"""Preprocessors by name: the built-in ones (`@register`), an installed package's (entry point group
`slameval.preprocessors`) and `package.module:Class`; a user's one is identified by its source."""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path

from scanio.errors import InputError
from slameval.preprocess.base import Preprocessor
from slameval.preprocess.config import PreprocessConfig

_REGISTRY: dict[str, type[Preprocessor]] = {}
# Installed packages offer preprocessors under this entry point group: `name = "package.module:Class"`.
PLUGIN_GROUP = "slameval.preprocessors"


def register(cls: type[Preprocessor]) -> type[Preprocessor]:
    """Class decorator: make `cls` available under `cls.name`."""
    _REGISTRY[cls.name] = cls
    return cls


def _plugins() -> dict[str, EntryPoint]:
    """The preprocessors installed packages declare (entry point group PLUGIN_GROUP), by name; looked up
    when a name is asked for, never at import."""
    return {ep.name: ep for ep in entry_points(group=PLUGIN_GROUP) if ep.name not in _REGISTRY}


def _loaded(name: str, load: Callable[[], object]) -> type[Preprocessor]:
    try:
        cls = load()
    except (ImportError, AttributeError, ValueError) as err:
        raise InputError(f"preprocessor {name!r}: cannot load it ({type(err).__name__}: {err})") from None
    if not (
        isinstance(cls, type)
        and issubclass(cls, Preprocessor)
        and isinstance(getattr(cls, "name", None), str)
    ):
        raise InputError(
            f"preprocessor {name!r}: {cls!r} is not a slameval.preprocess.Preprocessor subclass with a name"
        )
    return cls


def _from_module(spec: str) -> type[Preprocessor]:
    module, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module), attr)


def preprocessor_class(name: str) -> type[Preprocessor]:
    """The preprocessor class `name` names: a built-in one, one an installed package declares (entry point
    group PLUGIN_GROUP), or 'package.module:Class' imported from the Python path. InputError otherwise."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    plugin = _plugins().get(name)
    if plugin is not None:
        return _loaded(name, plugin.load)
    if ":" in name:
        return _loaded(name, lambda: _from_module(name))
    raise InputError(
        f"unknown preprocessor {name!r}; available: {', '.join(preprocessor_names())}, or "
        "'package.module:Class' (a slameval.preprocess.Preprocessor subclass)"
    )


def plugin_source(preprocessor: Preprocessor) -> str | None:
    """What a user's preprocessor is built from, for its runs' identity (an edited one is recomputed, never
    reused stale): the first 12 hex digits of a SHA-256 over its class's module file and, for one an
    installed package declares (entry point), that distribution's name, version and Python files. None for
    a built-in one (its revision() says when its output changed). InputError when the source is unreadable."""
    cls = type(preprocessor)
    if cls.__module__.startswith(f"{__package__}."):  # built in: cleaning.py, corruptions.py
        return None
    plugin = _plugins().get(preprocessor.config.name)
    return _source_digest(cls, None if plugin is None else plugin.name)


@functools.cache
def _source_digest(cls: type[Preprocessor], entry_point: str | None) -> str:
    # Cached per class: a process runs the code it imported, whatever the file holds by the next run.
    digest = hashlib.sha256()
    try:
        digest.update(Path(inspect.getsourcefile(cls) or "").read_bytes())
    except (TypeError, OSError):
        try:  # a class without a file of its own (a notebook's cell) has its source in linecache
            digest.update(inspect.getsource(cls).encode())
        except (TypeError, OSError) as err:
            raise InputError(
                f"preprocessor {cls.name!r}: cannot read its source ({err}), which its runs' identity "
                "needs; define it in a module file"
            ) from None
    dist = None if entry_point is None else _plugins()[entry_point].dist
    if dist is not None:
        digest.update(f"{dist.name} {dist.version}".encode())
        for file in sorted(dist.files or (), key=str):
            path = Path(str(dist.locate_file(file)))
            if file.suffix == ".py" and path.is_file():
                digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def preprocessor_names(include_corruptions: bool = False) -> list[str]:
    """The built-in preprocessor names in registration order (corruptions only if asked for), then those of
    installed plugins."""
    builtin = [name for name, cls in _REGISTRY.items() if include_corruptions or not cls.corruption]
    return builtin + sorted(_plugins())


def make_preprocessor(config: PreprocessConfig) -> Preprocessor:
    """Build the preprocessor `config.name` (see `preprocessor_class`); InputError for an unknown name or an
    unavailable option."""
    return preprocessor_class(config.name)(config)
