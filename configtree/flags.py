"""Typer commands whose options are fields of a model tree: `--config FILE`, `--set PATH=VALUE`, and named
flags each mapped to one field, their type and help taken from the field (nothing re-declared)."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, get_args, get_origin, get_type_hints

import click
import typer
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from rich.markup import escape
from typer.core import TyperCommand

from configtree.tree import ConfigError, TreeSources, build_tree, field_at, union_members
from configtree.yaml_dump import flow_scalar

# FieldFlag.switch_value of a flag that takes a value.
TAKES_VALUE: Any = object()


@dataclass(frozen=True)
class FieldFlag:
    """A command-line flag that sets one field of a tree.

    names: the click names: "--seq", or "--deskew/--no-deskew" for a boolean field. path: the dotted field
    ("slam.loops.enabled"). switch_value: for a flag without a value (--no-loop-closure), what it sets the
    field to; TAKES_VALUE: the flag takes the field's value. A flag whose value is not the field's own
    (--seeds N for the seeds 0 .. N-1) names its value_type, the convert from it to the field's value, and
    its help. aliases: more click names of a flag that takes a value (a short option: "-o"). argument: the
    metavar of a positional argument that gives the flag's value too ("DATA": `run DATA` as `run --data
    DATA`); a command has at most one."""

    names: str
    path: str
    switch_value: Any = TAKES_VALUE
    value_type: Any = None
    convert: Callable[[Any], Any] | None = None
    help: str | None = None
    aliases: tuple[str, ...] = ()
    argument: str | None = None

    @property
    def name(self) -> str:
        """The flag's first long name ("--no-loop-closure")."""
        return self.names.split("/")[0]

    @property
    def parameter(self) -> str:
        """The Python parameter typer passes the flag's value in."""
        return "flag_" + self.name.lstrip("-").replace("-", "_")

    @property
    def argument_parameter(self) -> str:
        """The Python parameter typer passes the positional argument's value in (its name in the help)."""
        return str(self.argument).lower()


def prefixed(prefix: str, flags: Sequence[FieldFlag]) -> list[FieldFlag]:
    """`flags` of a subtree, for the tree that holds it at field `prefix`."""
    return [replace(f, path=f"{prefix}.{f.path}") for f in flags]


def _value_type(info: FieldInfo, path: str) -> Any:
    """The type click parses a flag's value as; pydantic then validates it as the field's."""
    members = [m for m in union_members(info.annotation) if m is not type(None)]
    if len(members) != 1:
        raise TypeError(f"{path}: a flag needs a field of one type, not {info.annotation}")
    value_type = members[0]
    if get_origin(value_type) is list and get_args(value_type)[0] not in (str, int, float, Path):
        return list[str]  # typer takes lists of plain types only (a list of Literal values, say, it does not)
    return value_type


def field_help(info: FieldInfo, path: str, default: Any) -> str:
    """A flag's help: the field's description, its dotted path and default."""
    shown = "" if default is None else f", default {flow_scalar(default)}"
    return f"{info.description or ''} [{path}{shown}]".strip()


def _flag_parameters(model: type[BaseModel], flag: FieldFlag) -> list[inspect.Parameter]:
    """The typer parameters of `flag`: its option, and its positional argument when it has one."""
    info = field_at(model, flag.path)
    default = info.get_default(call_default_factory=True)
    if isinstance(default, BaseModel):
        raise TypeError(
            f"{flag.path}: a flag sets one value, not the group of fields {type(default).__name__}"
        )
    if flag.switch_value is not TAKES_VALUE:
        help_text = f"Sets {flag.path} to {flow_scalar(flag.switch_value)}: {info.description or ''}".strip()
        annotation: Any = Annotated[bool, typer.Option(flag.names, help=escape(help_text))]
        return [
            inspect.Parameter(
                flag.parameter, inspect.Parameter.KEYWORD_ONLY, default=False, annotation=annotation
            )
        ]
    value_type = flag.value_type or _value_type(info, flag.path)
    # typer renders help as rich markup, which would take "[all]" or "[none, light]" for tags and drop them
    help_text = escape(flag.help or field_help(info, flag.path, default))
    if flag.argument is not None:  # shown here too: typer drops an argument's help under click 8.5
        help_text += f" Also given as the positional argument {flag.argument}."
    option = typer.Option(flag.names, *flag.aliases, help=help_text, show_default=False)
    parameters = [
        inspect.Parameter(
            flag.parameter,
            inspect.Parameter.KEYWORD_ONLY,
            default=None,
            annotation=Annotated[value_type | None, option],
        )
    ]
    if flag.argument is not None:
        argument = typer.Argument(
            metavar=flag.argument, help=f"As {flag.name} {flag.argument}.", show_default=False
        )
        parameters.append(
            inspect.Parameter(
                flag.argument_parameter,
                inspect.Parameter.KEYWORD_ONLY,
                default=None,
                annotation=Annotated[value_type | None, argument],
            )
        )
    return parameters


def _field_value(flag: FieldFlag, value: Any) -> Any:
    """What a given flag sets its field to."""
    if flag.switch_value is not TAKES_VALUE:
        return flag.switch_value
    value = list(value) if isinstance(value, tuple) else value
    return value if flag.convert is None else flag.convert(value)


def _label(flag: FieldFlag, value: Any) -> str:
    if flag.switch_value is not TAKES_VALUE:
        return flag.name
    if isinstance(value, bool) and "/" in flag.names:
        return flag.names.split("/")[0 if value else 1]
    shown = " ".join(map(str, value)) if isinstance(value, list | tuple) else value
    return f"{flag.name} {shown}"


ConfigFileOption = Annotated[
    Path | None,
    typer.Option(
        "--config",
        "-c",
        help="YAML file of the configuration tree (`slameval config dump` writes one); a run's config.json "
        "works too. Flags and --set override its fields.",
        show_default=False,
    ),
]
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="PATH=VALUE, several space-separated: set the field at the dotted PATH of the tree "
        "(slam.loops.enabled=false, slam.odometry.data.max_range=80); VALUE is YAML. Applied last.",
        show_default=False,
    ),
]


def tree_command(
    model: type[BaseModel],
    flags: Sequence[FieldFlag] = (),
    parameter: str = "config",
    recorded_key: str | None = None,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorate a typer command that takes its configuration as `parameter: model`.

    The command gets --config, --set and `flags` as options, and is called with the tree they describe
    (build_tree: defaults < file < flags < --set) instead of them. recorded_key: see build_tree."""
    generated = [parameter for flag in flags for parameter in _flag_parameters(model, flag)]

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        hints = get_type_hints(func, include_extras=True)
        own = [
            p.replace(annotation=hints.get(p.name, p.annotation))
            for p in inspect.signature(func).parameters.values()
            if p.name != parameter
        ]
        extra = [
            inspect.Parameter(
                "config_file", inspect.Parameter.KEYWORD_ONLY, default=None, annotation=ConfigFileOption
            ),
            inspect.Parameter(
                "set_fields", inspect.Parameter.KEYWORD_ONLY, default=None, annotation=SetOption
            ),
        ]

        @functools.wraps(func)
        def command(**kwargs: Any) -> Any:
            sources = TreeSources(file=kwargs.pop("config_file"), sets=list(kwargs.pop("set_fields") or []))
            given: dict[str, str] = {}
            for flag in flags:
                value = kwargs.pop(flag.parameter)
                if flag.argument is not None:
                    value = one_of(flag.argument, kwargs.pop(flag.argument_parameter), flag.name, value)
                if value is None or value is False and flag.switch_value is not TAKES_VALUE:
                    continue
                if flag.path in given:
                    raise ConfigError(f"{given[flag.path]} and {flag.name} exclude each other; give one")
                given[flag.path] = flag.name
                sources.flags.append((_label(flag, value), flag.path, _field_value(flag, value)))
            return func(**kwargs, **{parameter: build_tree(model, sources, recorded_key)})

        parameters = [*own, *generated, *extra]
        command.__signature__ = inspect.Signature(parameters)  # type: ignore[attr-defined]
        command.__annotations__ = {p.name: p.annotation for p in parameters}
        return command

    return decorate


def one_of(argument: str, positional: Any, option: str, value: Any) -> Any:
    """The value given as the positional `argument` or as `option` (None when neither); ConfigError when
    both are."""
    if positional is not None and value is not None:
        raise ConfigError(f"{argument} and {option} exclude each other; give one")
    return value if positional is None else positional


def spread_multi_values(args: list[str], names: tuple[str, ...]) -> list[str]:
    """Rewrite `--opt a b c` as `--opt a --opt b --opt c` for the option names in `names`.

    Values after such an option belong to it until the next token that starts with '-'.
    """
    spread: list[str] = []
    current: str | None = None
    expect_value = False
    for token in args:
        if token.startswith("-"):
            name = token.split("=", 1)[0]
            current = name if name in names else None
            expect_value = current is not None and "=" not in token
            spread.append(token)
        elif current is not None and not expect_value:
            spread.extend([current, token])
        else:
            expect_value = False
            spread.append(token)
    return spread


class MultiValueCommand(TyperCommand):
    """A typer command whose options named in `multi_value_options` (a subclass sets them; here --set) take
    several space-separated values: `--seq 00 05` as `--seq 00 --seq 05`; so do their other names (-s)."""

    multi_value_options: tuple[str, ...] = ("--set",)

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        named = set(self.multi_value_options)
        names = tuple(name for p in self.params if named & set(p.opts) for name in p.opts)
        return super().parse_args(ctx, spread_multi_values(args, names))


def version_option(text: str) -> Any:
    """An eager `--version` option for a command group's callback: prints `text` ("slameval 0.1.0") and
    exits before any command runs."""

    def show(value: bool) -> None:
        if value:
            print(text)
            raise typer.Exit()

    return typer.Option("--version", help="Print the version and exit.", is_eager=True, callback=show)
