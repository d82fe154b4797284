"""A pydantic model tree as the one declaration of a program's options: read from YAML, overridden by dotted
`--set path=value` and by command-line flags generated from the fields' metadata, written back as YAML.

Used by both `slameval` and `dslr` (it imports neither): each model field declares its default, unit and help
once, and the command line, the YAML file and `config dump` all derive from it.
"""

from configtree.flags import (
    FieldFlag,
    MultiValueCommand,
    one_of,
    prefixed,
    spread_multi_values,
    tree_command,
)
from configtree.tree import ConfigError, TreeSources, build_tree, field_at, read_document
from configtree.yaml_dump import dump_yaml

__all__ = [
    "ConfigError",
    "FieldFlag",
    "MultiValueCommand",
    "TreeSources",
    "build_tree",
    "dump_yaml",
    "field_at",
    "one_of",
    "prefixed",
    "spread_multi_values",
    "read_document",
    "tree_command",
]
