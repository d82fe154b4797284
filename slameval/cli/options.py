"""What several commands share: the flags that set fields of a run's config tree, the options of `info`
and `simulate`, the executor, traffic seeds, and several values after one flag."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from configtree import ConfigError, FieldFlag, MultiValueCommand, one_of, prefixed
from slameval.single_run.config import RunConfig

# Short names mean the same in every command, kiss-icp's where it has one (-s sequence, -n n-scans, -c config,
# -d dataloader, -t topic): -s --seq, -n --frames, -p --preproc, -o --out (a folder), -c --config, -d
# --dataset, -t --topic. The data path is also the one positional argument, as kiss-icp's.

# The flags of a RunConfig's fields (relative paths; configtree.prefixed places them in a bigger tree). Type,
# help and default come from the fields; every other field is reached through --config or --set.
RUN_FLAGS: tuple[FieldFlag, ...] = (
    FieldFlag("--data", "data", argument="DATA"),
    FieldFlag("--dataset", "dataset", aliases=("-d",)),
    FieldFlag("--poses", "poses"),
    FieldFlag("--topic", "topic", aliases=("-t",)),
    FieldFlag("--rate", "rate_hz"),
    FieldFlag("--out", "out", aliases=("-o",)),
    FieldFlag("--frames", "frames", aliases=("-n", "--n-scans")),
    FieldFlag("--force", "force", switch_value=True),
    FieldFlag("--dynamic-classes", "preprocess.dynamic_classes"),
    FieldFlag("--no-loop-closure", "slam.loops.enabled", switch_value=False),
    FieldFlag("--static-scans", "static_scans", switch_value=True),
    FieldFlag("--map-voxel", "map.voxel_size_m"),
    FieldFlag("--no-map", "map.enabled", switch_value=False),
)
# The flags of the options of the preprocessors that reconstruct (dslr, dslr-seg).
RECONSTRUCTION_FLAGS: tuple[FieldFlag, ...] = (
    FieldFlag("--weights", "preprocess.weights"),
    FieldFlag("--seg-weights", "preprocess.seg_weights"),
    FieldFlag("--composition", "preprocess.composition"),
    FieldFlag("--on-rays/--network-xyz", "preprocess.on_rays"),
    FieldFlag("--sensor", "preprocess.sensor"),
)

DataOption = Annotated[
    Path | None,
    typer.Option(
        "--data",
        help=f"{RunConfig.model_fields['data'].description} Only `simulate` writes into a folder named here. "
        "Also given as the positional argument DATA.",
        show_default=False,
    ),
]
DataArgument = Annotated[
    Path | None, typer.Argument(metavar="DATA", help="As --data DATA.", show_default=False)
]


def data_path(argument: Path | None, option: Path | None) -> Path | None:
    """The data root given as the positional DATA or as --data (not both), or None."""
    return one_of("DATA", argument, "--data", option)


SeqOption = Annotated[str, typer.Option("--seq", "-s", help=RunConfig.model_fields["seq"].description)]
# The scan-source options of a command that reads a sequence without building a RunConfig (info).
DatasetOption = Annotated[
    str | None,
    typer.Option("--dataset", "-d", help=RunConfig.model_fields["dataset"].description, show_default=False),
]
PosesOption = Annotated[
    Path | None, typer.Option("--poses", help=RunConfig.model_fields["poses"].description, show_default=False)
]
TopicOption = Annotated[
    str | None,
    typer.Option("--topic", "-t", help=RunConfig.model_fields["topic"].description, show_default=False),
]
FramesOption = Annotated[
    int | None,
    typer.Option(
        "--frames",
        "-n",
        "--n-scans",
        min=2,
        help="Use only the first N frames (at least 2), for quick tries. Default: all frames.",
        show_default=False,
    ),
]


def _seed_range(n: int) -> list[int]:
    if n < 1:
        raise ConfigError(f"--seeds {n}: give at least 1")
    return list(range(n))


# Where the runs of compare and the sweeps run (grids.executors.ExecutorConfig, the tree's `executor`).
EXECUTOR_FLAGS: tuple[FieldFlag, ...] = tuple(
    prefixed(
        "executor",
        (FieldFlag("--executor", "kind"), FieldFlag("--jobs", "jobs"), FieldFlag("--address", "address")),
    )
)

# The traffic seeds of compare and the sweeps, as a list or as a count.
SEED_FLAGS: tuple[FieldFlag, ...] = (
    FieldFlag("--traffic-seeds", "traffic_seeds"),
    FieldFlag(
        "--seeds",
        "traffic_seeds",
        value_type=int,
        convert=_seed_range,
        help="N: the traffic seeds 0 .. N-1 (as --traffic-seeds 0 1 ... N-1).",
    ),
)


class SlamevalCommand(MultiValueCommand):
    """A command whose --seq, --preproc, --seg, --backend, --scenario, --traffic, --traffic-seed,
    --traffic-seeds and --set options take several space-separated values."""

    multi_value_options: tuple[str, ...] = (
        "--seq",
        "--preproc",
        "--seg",
        "--backend",
        "--scenario",
        "--traffic",
        "--traffic-seed",
        "--traffic-seeds",
        "--set",
    )
