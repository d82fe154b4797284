"""A model tree as YAML, each field under its description as a comment: a config file to start from."""

from __future__ import annotations

import textwrap
from typing import Any

import yaml
from pydantic import BaseModel
from pydantic_core import to_jsonable_python

COMMENT_WIDTH = 100  # characters per comment line, indentation included


def flow_scalar(value: Any) -> str:
    """One value (paths and the like as in JSON) in YAML flow style (lists and mappings on one line)."""
    text = yaml.safe_dump(
        to_jsonable_python(value), default_flow_style=True, width=1 << 16, sort_keys=False
    ).strip()
    return text.removesuffix("...").strip()


def _lines(model: BaseModel, indent: str) -> list[str]:
    lines: list[str] = []
    dumped = model.model_dump(mode="json")
    for name, info in type(model).model_fields.items():
        if info.description:
            width = max(COMMENT_WIDTH - len(indent) - 2, 40)
            lines += [
                f"{indent}# {line}" for line in textwrap.wrap(info.description, width, break_on_hyphens=False)
            ]
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            lines.append(f"{indent}{name}:")
            lines += _lines(value, indent + "  ")
        else:
            lines.append(f"{indent}{name}: {flow_scalar(dumped[name])}")
    return lines


def dump_yaml(model: BaseModel) -> str:
    """`model` as a YAML document that `build_tree` reads back to an equal model; nested models as blocks,
    other values in flow style, each field preceded by its description."""
    return "\n".join(_lines(model, "")) + "\n"
