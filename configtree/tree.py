"""Building a model tree from its sources: a YAML (or JSON) document, command-line flags, `--set` overrides.

Precedence, lowest first: the fields' defaults, the document, the flags, the `--set` overrides (in the order
given). Each source is validated as it is applied, so an error names the file or the flag that caused it
and the field, in one line (ConfigError).
"""

from __future__ import annotations

import copy
import json
import types
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

Model = TypeVar("Model", bound=BaseModel)


class ConfigError(ValueError):
    """A config document, flag or `--set` that does not fit the tree; the message is one line naming the
    file or flag and the field."""


def union_members(annotation: Any) -> tuple[Any, ...]:
    """The alternatives of a union annotation (X | None, Optional[X]), or the annotation alone."""
    if get_origin(annotation) in (Union, types.UnionType):
        return get_args(annotation)
    return (annotation,)


def submodel(annotation: Any) -> type[BaseModel] | None:
    """The model class a field annotation holds (through `| None`), or None for a leaf."""
    for member in union_members(annotation):
        if isinstance(member, type) and issubclass(member, BaseModel):
            return member
    return None


def item_model(annotation: Any) -> type[BaseModel] | None:
    """The model class of the items of a list / tuple annotation (list[M] | None), or None."""
    for member in union_members(annotation):
        if get_origin(member) in (list, tuple):
            for arg in get_args(member):
                model = submodel(arg)
                if model is not None:
                    return model
    return None


def field_at(model: type[BaseModel], path: str) -> FieldInfo:
    """The field at dotted `path` ("slam.odometry.data.deskew") of `model`; ConfigError naming the first part
    that is not a field, with the fields there are."""
    current: type[BaseModel] | None = model
    info: FieldInfo | None = None
    walked: list[str] = []
    for part in path.split("."):
        if current is None:
            raise ConfigError(f"{'.'.join(walked)} is a value, not a group of fields: no {path}")
        fields = current.model_fields
        if part not in fields:
            where = ".".join(walked) or "the top level"
            raise ConfigError(f"{path}: no field {part!r} at {where} (fields: {', '.join(fields)})")
        info = fields[part]
        walked.append(part)
        current = submodel(info.annotation)
    assert info is not None
    return info


def unknown_fields(model: type[BaseModel], data: Any, prefix: str = "") -> Iterator[str]:
    """Dotted paths of the keys in `data` (a document for `model`) that name no field, depth first.

    pydantic ignores unknown keys in models that do not forbid them (upstream ones included); a misspelt
    option would then silently keep its default."""
    if not isinstance(data, Mapping):
        return
    for key, value in data.items():
        path = f"{prefix}{key}"
        info = model.model_fields.get(key) if isinstance(key, str) else None
        if info is None:
            yield path
            continue
        nested = submodel(info.annotation)
        if nested is not None:
            yield from unknown_fields(nested, value, f"{path}.")
        items = item_model(info.annotation)
        if items is not None and isinstance(value, list):
            for i, item in enumerate(value):
                yield from unknown_fields(items, item, f"{path}.{i}.")


def read_document(path: Path) -> dict[str, Any]:
    """The mapping in a YAML file (JSON when it ends in .json: JSON's 1e-05 is no YAML 1.1 float);
    ConfigError naming the file when it is missing, unreadable, malformed or not a mapping."""
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the config file ({err.strerror or err})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file") from None
    try:
        data = json.loads(text) if Path(path).suffix == ".json" else yaml.safe_load(text)
    except json.JSONDecodeError as err:
        raise ConfigError(
            f"{path}: not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})"
        ) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{path}: not valid YAML ({where}{problem})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the config file holds a {type(data).__name__}, not a mapping of fields")
    return data


@dataclass
class TreeSources:
    """What the command line says about a tree.

    file: a YAML / JSON document of the tree (None: defaults). document: the tree as a mapping instead of
    a file (a model's `model_dump()`, from a library caller). flags: (label, dotted path, value) of each
    flag given, the label as the user typed it ("--frames 3"). sets: the `--set PATH=VALUE` texts, VALUE
    read as YAML ("false", "0.5", "[1, 2]", "null")."""

    file: Path | None = None
    document: dict[str, Any] | None = None
    flags: list[tuple[str, str, Any]] = field(default_factory=list)
    sets: list[str] = field(default_factory=list)


def _put(data: dict[str, Any], path: str, value: Any) -> None:
    *groups, leaf = path.split(".")
    for part in groups:
        child = data.get(part)
        if not isinstance(child, dict):
            child = data[part] = {}
        data = child
    data[leaf] = value


def _validated(model: type[Model], data: dict[str, Any], where: str) -> Model:
    try:
        return model.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        path = ".".join(str(part) for part in first["loc"]) or "the top level"
        raise ConfigError(f"{where}: {path}: {first['msg']}") from None


def _known_validated(model: type[Model], data: dict[str, Any], where: str) -> Model:
    """`data` validated as `model`, after refusing a key that names no field: a misspelt option, nested or
    in a list item, would otherwise keep its default without a word."""
    unknown = next(unknown_fields(model, data), None)
    if unknown is not None:
        raise ConfigError(f"{where}: {unknown}: no such field (`config dump` lists them)")
    return _validated(model, data, where)


def parse_set(text: str, model: type[BaseModel]) -> tuple[str, Any]:
    """(dotted path, value) of a `--set PATH=VALUE` text; ConfigError naming it when malformed, when PATH is
    no field of `model` or VALUE no YAML."""
    path, sep, value = text.partition("=")
    path = path.strip()
    if not sep or not path:
        raise ConfigError(f"--set {text}: expected PATH=VALUE, e.g. slam.loops.enabled=false")
    try:
        field_at(model, path)
    except ConfigError as err:
        raise ConfigError(f"--set {text}: {err}") from None
    try:
        return path, yaml.safe_load(value) if value.strip() else None
    except yaml.YAMLError:
        raise ConfigError(f"--set {text}: the value is no YAML scalar or list") from None


def build_tree(model: type[Model], sources: TreeSources, recorded_key: str | None = None) -> Model:
    """The tree `sources` describe, validated; ConfigError (one line: the file or flag, the field, the
    problem) for a bad document, an unknown field or a value of the wrong type.

    recorded_key: a document with this top-level key (a record of a finished job, which also holds other
    things) is read from under it."""
    data: dict[str, Any] = copy.deepcopy(sources.document or {})
    where = "defaults" if sources.document is None else "the config given"
    if sources.file is not None:
        where = str(sources.file)
        data = read_document(sources.file)
        if recorded_key is not None and isinstance(data.get(recorded_key), dict):
            data = data[recorded_key]
    tree = _known_validated(model, data, where)
    for label, path, value in sources.flags:
        _put(data, path, value)
        tree = _known_validated(model, data, label)
    for text in sources.sets:
        path, value = parse_set(text, model)
        _put(data, path, value)
        tree = _known_validated(model, data, f"--set {text}")
    return tree
