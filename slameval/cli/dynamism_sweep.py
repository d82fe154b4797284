"""`slameval dynamism-sweep`: SLAM error against the share of moving points, one curve per preprocessor."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from scanio.errors import InputError
from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import (
    ALL,
    DataOption,
    DynamicClassesOption,
    ForceOption,
    FramesOption,
    MultiValueCommand,
    NoLoopClosureOption,
    OutOption,
    PreprocListOption,
    SeedsOption,
    SegListOption,
    TrafficSeedsOption,
    chosen_seeds,
    chosen_variants,
)
from slameval.cli.run import build_run_config
from slameval.data.simtown import TRAFFIC_DENSITIES
from slameval.dynamism_sweep import DynamismSweepConfig, markdown_report, run_dynamism_sweep
from slameval.preprocess import PreprocessConfig

DEFAULT_SEEDS = 3


@app.command("dynamism-sweep", cls=MultiValueCommand)
def dynamism_sweep(
    seq: Annotated[
        str,
        typer.Option(
            "--seq",
            help="A built-in SimTown drive (00-10, or a scenario such as 05-platoon): its town, route, "
            "parked cars and scenario are kept, its moving traffic is set by --traffic.",
        ),
    ] = "05",
    traffic: Annotated[
        list[str],
        typer.Option(
            "--traffic",
            help="Moving-traffic densities, several space-separated: "
            + ", ".join(f"{name} ({value:g})" for name, value in TRAFFIC_DENSITIES.items())
            + " moving cars and pedestrians per 100 m of road, or numbers. none (nothing moving) is always "
            "run: each preprocessor's reference.",
        ),
    ] = list(TRAFFIC_DENSITIES),  # noqa: B006 (typer needs a list default; it is not mutated)
    preproc: PreprocListOption = [ALL],  # noqa: B006
    seg: SegListOption = ["gt"],  # noqa: B006
    dynamic_classes: DynamicClassesOption = "movable",
    traffic_seeds: TrafficSeedsOption = None,
    seeds: SeedsOption = None,
    k: Annotated[
        float,
        typer.Option(
            "--k", help="Crossing rule: a preprocessor's mean ATE first exceeds K (> 1) x its ATE at none."
        ),
    ] = 2.0,
    frames: FramesOption = None,
    data: DataOption = None,
    out: OutOption = Path("runs"),
    no_loop_closure: NoLoopClosureOption = False,
    force: ForceOption = False,
) -> None:
    """The same drive at increasing moving-traffic density, every preprocessor, several traffic seeds: SLAM
    ATE against the moving-point share MD%, and where each preprocessor's ATE first doubles.

    Each density D and traffic seed K is the SimTown sequence <seq>-<D>[-t<K>] (generated on first use
    without --data); every preprocessor (and pure-dynamic, the reference) runs on each, reusing finished
    runs. Per density: MD% (the percent of a scan's points on moving objects, mean over the seeds), each
    preprocessor's mean ATE ± sample sd over the seeds and its paired verdict against pure-dynamic (see
    `compare`). Per preprocessor: the MD% at which its mean ATE first exceeds K x its ATE with no moving
    traffic (linearly interpolated between densities), or that it never does. Default seeds: 0-2. Writes
    OUT/SEQ/dynamism[-odometry][-firstN]-seeds-K-.../ (dynamism.md, dynamism.csv, dynamism-trials.csv,
    dynamism.json, dynamism.png: one curve per preprocessor, error bars ± sd, dashed lines at K x each
    curve's first value) atomically. Bad input exits 2.
    """
    if k <= 1.0:
        raise InputError(f"--k {k:g}: the crossing factor must be above 1")
    preprocess = PreprocessConfig(dynamic_classes=dynamic_classes)
    config = DynamismSweepConfig(
        seq=seq,
        densities=traffic,
        traffic_seeds=chosen_seeds(traffic_seeds, seeds) or list(range(DEFAULT_SEEDS)),
        k=k,
        preprocessors=chosen_variants(preproc, seg, preprocess),
        run=build_run_config(seq, preprocess, data, out, no_loop_closure, force, frames),
    )
    stderr = Console(stderr=True)
    with ProgressBars(stderr) as progress:
        result = run_dynamism_sweep(config, progress)
    print(markdown_report(result), end="")
    stderr.print(f"sweep: {result.folder} ({result.markdown.name}, {result.figure.name}, CSV, JSON)")
