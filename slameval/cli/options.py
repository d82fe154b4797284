"""CLI options shared by several commands, defined once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, get_args

import click
import typer
from typer.core import TyperCommand

from scanio.errors import InputError
from slameval.preprocess import (
    Composition,
    DynamicClasses,
    PreprocessConfig,
    SegSource,
    Sensor,
    preprocess_variants,
    preprocessor_names,
)

ALL = "all"

DataOption = Annotated[
    Path | None,
    typer.Option(
        "--data",
        help="KITTI odometry root (holds sequences/NN/ and poses/NN.txt); only `simulate` writes into a "
        "folder named here. Default: $SLAMEVAL_DATA, else the per-user cache, where built-in SimTown "
        "sequences are generated on first use.",
        show_default=False,
    ),
]

SeqOption = Annotated[
    str,
    typer.Option(
        "--seq",
        help="Sequence id: a KITTI odometry sequence under --data (two digits, e.g. 05), "
        "or the id of a built-in SimTown sequence.",
    ),
]

PreprocListOption = Annotated[
    list[str],
    typer.Option(
        "--preproc",
        help=f"Preprocessors, one or several, or '{ALL}' (every one of: "
        f"{', '.join(preprocessor_names())}; those needing labels are skipped for unlabelled sequences).",
    ),
]

SegListOption = Annotated[
    list[str],
    typer.Option(
        "--seg",
        help="Segmentation sources for the preprocessors that segment (detect-delete, dslr-seg), one or "
        "both: gt = the labels (GT-Seg), model = the U-Net (Model-Seg); one row per source.",
    ),
]


def chosen_variants(
    preproc: list[str], seg: list[str], preprocess: PreprocessConfig
) -> list[PreprocessConfig]:
    """The preprocessor configs --preproc and --seg name (`preprocess` with each name, once per segmentation
    source for those that segment); InputError for 'all' among other names or an unknown source."""
    use_all = ALL in preproc
    if use_all and len(preproc) > 1:
        raise InputError(f"--preproc {ALL} cannot be combined with other names ({' '.join(preproc)})")
    names = preprocessor_names() if use_all else list(dict.fromkeys(preproc))
    segs = list(dict.fromkeys(seg))
    unknown = [s for s in segs if s not in get_args(SegSource)]
    if unknown:
        raise InputError(f"--seg {unknown[0]!r}: not a segmentation source; use gt, model or both")
    return preprocess_variants(names, segs, preprocess)  # type: ignore[arg-type]


SegOption = Annotated[
    SegSource,
    typer.Option(
        "--seg",
        help="Where detect-delete's and dslr-seg's dynamic/static segmentation comes from: gt = the "
        "per-point labels (GT-Seg), model = the shipped U-Net or --seg-weights (Model-Seg).",
    ),
]

DynamicClassesOption = Annotated[
    DynamicClasses,
    typer.Option(
        "--dynamic-classes",
        help="Which labels count as dynamic: moving = the moving classes 252-259 only; movable = also every "
        "movable class (parked cars, standing people), as in the paper.",
    ),
]

WeightsOption = Annotated[
    Path | None,
    typer.Option(
        "--weights",
        help="DSLR autoencoder weights file for dslr and dslr-seg (what `dslr train adv` writes). "
        "Default: the shipped dslr/weights/dslr.pt (16-beam sequences: dslr/weights/vlp16/dslr.pt).",
        show_default=False,
    ),
]

SegWeightsOption = Annotated[
    Path | None,
    typer.Option(
        "--seg-weights",
        help="U-Net weights file for --seg model (what `dslr train seg` writes). "
        "Default: the shipped dslr/weights/seg.pt (16-beam sequences: dslr/weights/vlp16/seg.pt).",
        show_default=False,
    ),
]

CompositionOption = Annotated[
    Composition,
    typer.Option(
        "--composition",
        help="dslr-seg output: range-image = the paper's mask * reconstruction + (1 - mask) * input on the "
        "network window (40 x 512 for hdl64, 16 x 512 for vlp16; rows outside it keep their points), the "
        "lower ATE on SimTown 00-10; full-resolution = every static input point kept, reconstructed points "
        "added only in the dynamic cells, the lower Chamfer distance to the static scene.",
    ),
]

OnRaysOption = Annotated[
    bool,
    typer.Option(
        "--on-rays/--network-xyz",
        help="dslr, dslr-seg: put each reconstructed point on its range-image cell's ray (the mean "
        "direction of the scan's points there) at the network's range, or keep the decoder's own x, y, z "
        "(the paper's output, blurred between cells).",
    ),
]

SensorOption = Annotated[
    Sensor | None,
    typer.Option(
        "--sensor",
        help="LiDAR preset the range-image models assume (hdl64 or vlp16). "
        "Default: the sequence's metadata.json, else hdl64 (KITTI).",
        show_default=False,
    ),
]

OutOption = Annotated[
    Path,
    typer.Option("--out", help="Folder for run directories; each run goes to OUT/SEQ/NAME."),
]

NoLoopClosureOption = Annotated[
    bool,
    typer.Option("--no-loop-closure", help="Odometry alone: no loop-closure detection, no pose graph."),
]

DeskewOption = Annotated[
    bool | None,
    typer.Option(
        "--deskew/--no-deskew",
        help="KISS-ICP's motion compensation of each scan, point times from the azimuths. Default: on where "
        "the sequence's metadata says its scans are motion-distorted (SimTown's sweeping sensor), off "
        "otherwise (KITTI odometry's scans come motion-compensated). A run that differs from the default "
        "is named ...-deskew / ...-no-deskew.",
        show_default=False,
    ),
]

ForceOption = Annotated[
    bool,
    typer.Option(
        "--force", help="Recompute a run even when a finished run directory with the same config exists."
    ),
]

FramesOption = Annotated[
    int | None,
    typer.Option(
        "--frames",
        min=2,
        help="Use only the first N frames (at least 2), for quick tries. Default: all frames.",
        show_default=False,
    ),
]


TrafficSeedsOption = Annotated[
    list[int] | None,
    typer.Option(
        "--traffic-seeds",
        min=0,
        help="Traffic seeds, several space-separated: --traffic-seeds 0 1 2 3 4. Each sequence is run once "
        "per seed K on its SimTown variant <id>[-<scenario>][-<density>]-t<K> (the same drive through other "
        "moving traffic; 0 is the sequence itself), generated on first use. Excludes --seeds.",
        show_default=False,
    ),
]

SeedsOption = Annotated[
    int | None,
    typer.Option(
        "--seeds",
        min=1,
        help="N: the traffic seeds 0 .. N-1 (as --traffic-seeds 0 1 ... N-1). Excludes --traffic-seeds.",
        show_default=False,
    ),
]


def chosen_seeds(traffic_seeds: list[int] | None, seeds: int | None) -> list[int] | None:
    """The traffic seeds of --traffic-seeds or --seeds N (0 .. N-1), in the order given, each once; None when
    neither is given. InputError when both are."""
    if traffic_seeds and seeds is not None:
        raise InputError("--traffic-seeds and --seeds exclude each other; give one")
    if seeds is not None:
        return list(range(seeds))
    return list(dict.fromkeys(traffic_seeds)) if traffic_seeds else None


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
    """A command whose --seq, --preproc, --seg, --scenario, --traffic, --traffic-seed and --traffic-seeds
    options take several space-separated values."""

    multi_value_options: tuple[str, ...] = (
        "--seq",
        "--preproc",
        "--seg",
        "--scenario",
        "--traffic",
        "--traffic-seed",
        "--traffic-seeds",
    )

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        return super().parse_args(ctx, spread_multi_values(args, self.multi_value_options))
