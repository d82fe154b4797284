"""`slameval run`: one sequence through one preprocessor and the SLAM backend, scored, into a run folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import (
    CompositionOption,
    DataOption,
    DeskewOption,
    DynamicClassesOption,
    ForceOption,
    FramesOption,
    NoLoopClosureOption,
    OnRaysOption,
    OutOption,
    SegOption,
    SegWeightsOption,
    SensorOption,
    SeqOption,
    WeightsOption,
)
from slameval.evaluate import RunConfig, RunOutcome, evaluate
from slameval.metrics import TrajectoryMetrics
from slameval.preprocess import PreprocessConfig, preprocessor_names
from slameval.slam import LoopClosureConfig, OdometryConfig, SlamConfig


def build_run_config(
    seq: str,
    preprocess: PreprocessConfig,
    data: Path | None,
    out: Path,
    no_loop_closure: bool,
    force: bool,
    frames: int | None,
    deskew: bool | None = None,
) -> RunConfig:
    """The RunConfig the shared `run` / `compare` flags describe."""
    slam = SlamConfig(
        loops=LoopClosureConfig(enabled=not no_loop_closure), odometry=OdometryConfig(deskew=deskew)
    )
    return RunConfig(
        seq=seq, data=data, out=out, frames=frames, force=force, preprocess=preprocess, slam=slam
    )


def _fmt(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def outcome_table(outcome: RunOutcome) -> Table:
    """The run's scores (SLAM and odometry alone side by side) as a rich table."""
    m = outcome.metrics
    title = f"sequence {m.sequence}, {m.run}: {m.frames} frames, {m.frames_per_second:.1f} frames/s"
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("SLAM", justify="right")
    table.add_column("odometry", justify="right")
    rows: list[tuple[str, str, int]] = [
        ("ATE (m)", "ate_m", 3),
        ("drift (m)", "drift_m", 3),
        ("RPE trans (m)", "rpe_trans_m", 4),
        ("RPE rot (deg)", "rpe_rot_deg", 4),
        ("KITTI t_err (%)", "kitti_t_err_pct", 3),
        ("KITTI r_err (deg/100 m)", "kitti_r_err_deg_per_100m", 3),
    ]
    scores: list[TrajectoryMetrics | None] = [m.slam, m.odometry]
    for label, field, digits in rows:
        table.add_row(label, *(_fmt(None if s is None else getattr(s, field), digits) for s in scores))
    wrong = "-" if m.closures_wrong is None else str(m.closures_wrong)
    table.add_row("loop closures accepted / wrong", f"{m.closures_accepted} / {wrong}", "")
    if m.gt_returns is not None:
        table.add_row("ground-truth returns closed / all", f"{m.returns_closed} / {m.gt_returns}", "")
    return table


PreprocOption = Annotated[
    str,
    typer.Option("--preproc", help=f"Preprocessor, one of: {', '.join(preprocessor_names())}."),
]


@app.command()
def run(
    preproc: PreprocOption = "pure-dynamic",
    seq: SeqOption = "05",
    data: DataOption = None,
    out: OutOption = Path("runs"),
    seg: SegOption = "gt",
    dynamic_classes: DynamicClassesOption = "movable",
    weights: WeightsOption = None,
    seg_weights: SegWeightsOption = None,
    composition: CompositionOption = "range-image",
    on_rays: OnRaysOption = True,
    sensor: SensorOption = None,
    no_loop_closure: NoLoopClosureOption = False,
    deskew: DeskewOption = None,
    force: ForceOption = False,
    frames: FramesOption = None,
) -> None:
    """Run one sequence through one preprocessor and KISS-ICP + loop-closure SLAM; score it against GT.

    Writes OUT/SEQ/NAME/ (poses in KITTI and TUM format, metrics.json, config.json, loop_closures.csv,
    trajectory.png) atomically and prints the scores. A finished run with the same config is reused
    (recomputed, with a warning, when the installed package versions differ from those it recorded). Runs
    of the same config into the same OUT take turns: a second one waits for the first, then reuses it.
    Without ground-truth poses the run is written but not scored. Bad input exits with code 2 before the
    work: --out not writable, an empty or truncated scan (under 100 points or 5 % of the median), frame
    numbers with gaps, non-rigid poses, times that do not increase; a scan the preprocessor empties stops
    the run naming its file and frame.
    """
    preprocess = PreprocessConfig(
        name=preproc,
        seg=seg,
        dynamic_classes=dynamic_classes,
        weights=weights,
        seg_weights=seg_weights,
        composition=composition,
        on_rays=on_rays,
        sensor=sensor,
    )
    config = build_run_config(seq, preprocess, data, out, no_loop_closure, force, frames, deskew)
    stderr = Console(stderr=True)
    with ProgressBars(stderr) as progress:
        outcome = evaluate(config, progress)
    Console().print(outcome_table(outcome))
    if outcome.reused:
        stderr.print(f"reused the finished run {outcome.path} (--force recomputes)")
    if outcome.metrics.no_score_reason:
        stderr.print(f"no score possible: {outcome.metrics.no_score_reason}; poses written to {outcome.path}")
    else:
        stderr.print(f"run directory: {outcome.path}")
