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
    SeedsOption,
    SegWeightsOption,
    SensorOption,
    TrafficSeedsOption,
    WeightsOption,
    chosen_seeds,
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
    traffic_seeds: TrafficSeedsOption = None,
    seeds: SeedsOption = None,
) -> None:
    """Run every sequence (x traffic seed) through every preprocessor (reusing finished runs) and print the
    SLAM table.

    Rows sequence x preprocessor; columns N (trials), ATE (m), ATE of odometry alone (m), drift (m), RPE
    translation (m) and rotation (deg), loop closures accepted, the Chamfer distance to the static scene
    (m²), the sequence's dynamism S% / SD% / MD% (each the mean ± sd over the traffic seeds), wrong closures
    (> 1 m off the ground truth, total), and the comparison with pure-dynamic (always run, the reference) on
    the same seeds: the ATE ratio (geometric mean) and difference with 95% percentile-bootstrap intervals, the
    Wilcoxon signed-rank p, and the verdict: better / worse when the whole ratio interval lies below / above
    1, else no decision (always with fewer than 4 seeds; without seeds "no decision (1 trial)"). Writes
    OUT/compare.md, OUT/compare.csv (one row per cell), OUT/compare-runs.csv (one row per run),
    OUT/SEQ/compare-ate.png (ATE spread per preprocessor) and OUT/RUNSEQ/compare.png (trajectories). A rerun
    after an interruption resumes; --force recomputes. Bad input exits with code 2.
    """
    trial_seeds = chosen_seeds(traffic_seeds, seeds)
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
    comparison = compare_runs(
        seqs, variants, base, console=stderr, skip_unlabelled=use_all, seeds=trial_seeds
    )
    for note in comparison.skipped:
        stderr.print(f"skipped {note}")
    print(markdown_table(comparison.cells), end="")
    stderr.print(f"table: {comparison.markdown}, {comparison.csv}, {comparison.runs_csv}")
    for figure in comparison.figures:
        stderr.print(f"figure: {figure}")
