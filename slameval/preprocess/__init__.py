"""Scan preprocessors: what is done to each scan before SLAM sees it, one small class each, in a registry.

A preprocessor has a `name`, takes a `Scan` and returns a `Scan` (points stay in the sensor frame, metres).
It is built from `PreprocessConfig` (the command-line choices) and reports in `settings()` the part of the
config its output depends on (what a run directory records). A built-in preprocessor registers itself
with `@register` and every command that takes `--preproc` offers it; a user's own comes from an installed
package's entry point (group `slameval.preprocessors`) or as `--preproc package.module:Class`. Every built-in
one, the corruptions the sweeps use included, is registered when this package is loaded (its modules:
config, base, registry, cleaning, corruptions, rows), so the registry is complete once it is imported.
"""

from slameval.preprocess.base import NETWORK_PASS_COST, Preprocessor
from slameval.preprocess.cleaning import (
    DetectDelete,
    Dslr,
    DslrSeg,
    PureDynamic,
    Segmenting,
    network_revision,
    weights_tag,
)
from slameval.preprocess.config import Composition, DynamicClasses, PreprocessConfig, SegSource, Sensor
from slameval.preprocess.corruptions import GaussianNoise, StaticSubsample
from slameval.preprocess.registry import (
    PLUGIN_GROUP,
    make_preprocessor,
    plugin_source,
    preprocessor_class,
    preprocessor_names,
    register,
)
from slameval.preprocess.rows import ALL, PreprocessorRows, preprocess_variants, preprocessor_label

__all__ = [
    "ALL",
    "NETWORK_PASS_COST",
    "PLUGIN_GROUP",
    "Composition",
    "DetectDelete",
    "Dslr",
    "DslrSeg",
    "DynamicClasses",
    "GaussianNoise",
    "PreprocessConfig",
    "Preprocessor",
    "PreprocessorRows",
    "PureDynamic",
    "SegSource",
    "Segmenting",
    "Sensor",
    "StaticSubsample",
    "make_preprocessor",
    "network_revision",
    "plugin_source",
    "preprocess_variants",
    "preprocessor_class",
    "preprocessor_label",
    "preprocessor_names",
    "register",
    "weights_tag",
]
