"""`slameval compare`: the paper's SLAM table for any sequences and preprocessors, plus overlay figures."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, get_args

import typer
from rich.console import Console

from slameval.cli.app import app
from slameval.cli.options import (
    CompositionOption,
    DataOption,
    DynamicClassesOption,
    ForceOption,
    FramesOption,
    MultiValueCommand,
    NoLoopClosureOption,
    OnRaysOption,
    OutOption,
    SegWeightsOption,
    SensorOption,
    WeightsOption,
)
from slameval.cli.run import build_run_config
from slameval.compare import compare_runs, markdown_table
from slameval.errors import InputError
from slameval.preprocess import PreprocessConfig, SegSource, preprocess_variants, preprocessor_names

ALL = "all"


@app.command(cls=MultiValueCommand)
def compare(
    seq: Annotated[
        list[str],
        typer.Option("--seq", help="Sequence ids, one or several: --seq 00 05 07 (KITTI or SimTown ids)."),
    ] = ["05"],  # noqa: B006 (typer needs a list default; it is not mutated)
    preproc: Annotated[
        list[str],
        typer.Option(
            "--preproc",
            help=f"Preprocessors, one or several, or '{ALL}' (every one of: "
            f"{', '.join(preprocessor_names())}; those needing labels are skipped for unlabelled sequences).",
        ),
    ] = [ALL],  # noqa: B006
    data: DataOption = None,
    out: OutOption = Path("runs"),
    seg: Annotated[
        list[str],
        typer.Option(
            "--seg",
            help="Segmentation sources for the preprocessors that segment (detect-delete, dslr-seg), one or "
            "both: gt = the labels (GT-Seg), model = the U-Net (Model-Seg); one row per source.",
        ),
    ] = ["gt"],  # noqa: B006
    dynamic_classes: DynamicClassesOption = "movable",
    weights: WeightsOption = None,
    seg_weights: SegWeightsOption = None,
    composition: CompositionOption = "range-image",
    on_rays: OnRaysOption = True,
    sensor: SensorOption = None,
    no_loop_closure: NoLoopClosureOption = False,
    force: ForceOption = False,
    frames: FramesOption = None,
) -> None:
    """Run every sequence through every preprocessor (reusing finished runs) and print the SLAM table.

    Rows sequence x preprocessor; columns ATE (m), ATE of odometry alone (m), drift (m), RPE translation (m)
    and rotation (deg), loop closures accepted and wrong (> 1 m or 3 deg off the ground truth), and the
    sequence's dynamism S% / SD% / MD%. Writes OUT/compare.md, OUT/compare.csv and OUT/SEQ/compare.png. A
    rerun after an interruption resumes; --force recomputes. Bad input exits with code 2.
    """
    use_all = ALL in preproc
    if use_all and len(preproc) > 1:
        raise InputError(f"--preproc {ALL} cannot be combined with other names ({' '.join(preproc)})")
    names = preprocessor_names() if use_all else list(dict.fromkeys(preproc))
    preprocess = PreprocessConfig(
        dynamic_classes=dynamic_classes,
        weights=weights,
        seg_weights=seg_weights,
        composition=composition,
        on_rays=on_rays,
        sensor=sensor,
    )
    segs = list(dict.fromkeys(seg))
    unknown = [s for s in segs if s not in get_args(SegSource)]
    if unknown:
        raise InputError(f"--seg {unknown[0]!r}: not a segmentation source; use gt, model or both")
    variants = preprocess_variants(names, segs, preprocess)  # type: ignore[arg-type]
    base = build_run_config(seq[0], preprocess, data, out, no_loop_closure, force, frames)
    stderr = Console(stderr=True)
    seqs = list(dict.fromkeys(seq))
    comparison = compare_runs(seqs, variants, base, console=stderr, skip_unlabelled=use_all)
    for note in comparison.skipped:
        stderr.print(f"skipped {note}")
    print(markdown_table(comparison.rows), end="")
    stderr.print(f"table: {comparison.markdown}, {comparison.csv}")
    for figure in comparison.figures:
        stderr.print(f"figure: {figure}")
