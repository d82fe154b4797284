"""`slameval compare`: the paper's SLAM table for any sequences and preprocessors, plus overlay figures."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import (
    ALL,
    CompositionOption,
    DataOption,
    DynamicClassesOption,
    ForceOption,
    FramesOption,
    MultiValueCommand,
    NoLoopClosureOption,
    OnRaysOption,
    OutOption,
    PreprocListOption,
    SeedsOption,
    SegListOption,
    SegWeightsOption,
    SensorOption,
    TrafficSeedsOption,
    WeightsOption,
    chosen_seeds,
    chosen_variants,
)
from slameval.cli.run import build_run_config
from slameval.compare import compare_runs, markdown_table
from slameval.preprocess import PreprocessConfig


@app.command(cls=MultiValueCommand)
def compare(
    seq: Annotated[
        list[str],
        typer.Option("--seq", help="Sequence ids, one or several: --seq 00 05 07 (KITTI or SimTown ids)."),
    ] = ["05"],  # noqa: B006 (typer needs a list default; it is not mutated)
    preproc: PreprocListOption = [ALL],  # noqa: B006 (typer needs a list default; it is not mutated)
    data: DataOption = None,
    out: OutOption = Path("runs"),
    seg: SegListOption = ["gt"],  # noqa: B006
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
    (> 1 m or 3 deg off the ground truth, total), and the comparison with pure-dynamic (always run, the
    reference) on the same seeds: the ATE ratio (geometric mean) and difference with 95% percentile-bootstrap
    intervals, the Wilcoxon signed-rank p, and the verdict: better / worse when the whole ratio interval lies
    below / above 1, else no decision (always with fewer than 4 seeds; without seeds "no decision (1
    trial)"). Writes OUT/compare.md, OUT/compare.csv (one row per cell), OUT/compare-runs.csv (one row per
    run), OUT/SEQ/compare-ate.png (ATE spread per preprocessor) and OUT/RUNSEQ/compare.png (trajectories). A
    rerun after an interruption resumes; --force recomputes. Bad input exits with code 2.
    """
    trial_seeds = chosen_seeds(traffic_seeds, seeds)
    preprocess = PreprocessConfig(
        dynamic_classes=dynamic_classes,
        weights=weights,
        seg_weights=seg_weights,
        composition=composition,
        on_rays=on_rays,
        sensor=sensor,
    )
    variants = chosen_variants(preproc, seg, preprocess)
    use_all = ALL in preproc
    base = build_run_config(seq[0], preprocess, data, out, no_loop_closure, force, frames)
    stderr = Console(stderr=True)
    seqs = list(dict.fromkeys(seq))
    with ProgressBars(stderr) as progress:
        comparison = compare_runs(
            seqs, variants, base, progress=progress, skip_unlabelled=use_all, seeds=trial_seeds
        )
    for note in comparison.skipped:
        stderr.print(f"skipped {note}")
    print(markdown_table(comparison.cells), end="")
    stderr.print(f"table: {comparison.markdown}, {comparison.csv}, {comparison.runs_csv}")
    for figure in comparison.figures:
        stderr.print(f"figure: {figure}")
