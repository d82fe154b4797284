"""`slameval run`: one sequence through one preprocessor and the SLAM backend, scored, into a run folder."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from configtree import FieldFlag, MultiValueCommand, tree_command
from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import RECONSTRUCTION_FLAGS, RUN_FLAGS
from slameval.scoring.metrics import TrajectoryMetrics
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.single_run.results import RunOutcome

RUN_COMMAND_FLAGS = (
    FieldFlag("--preproc", "preprocess.name", aliases=("-p",)),
    FieldFlag("--seq", "seq", aliases=("-s",)),
    FieldFlag("--seg", "preprocess.seg"),
    FieldFlag("--deskew/--no-deskew", "slam.odometry.data.deskew"),
    FieldFlag("--backend", "slam.odometry.backend"),
    *RUN_FLAGS,
    *RECONSTRUCTION_FLAGS,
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


@app.command(cls=MultiValueCommand)
@tree_command(RunConfig, RUN_COMMAND_FLAGS, recorded_key="config")
def run(config: RunConfig) -> None:
    """Run one sequence through one preprocessor and KISS-ICP + loop-closure SLAM; score it against GT.

    The run is the config tree (`slameval config dump` writes it with every field's help): the defaults,
    then --config FILE (a run's config.json repeats that run), then the flags, then --set. Writes
    OUT/SEQ/NAME/ (poses in KITTI and TUM format, metrics.json, config.json, loop_closures.csv,
    trajectory.png) atomically and prints the scores. A finished run with the same config is reused
    (recomputed, with a warning, when the installed package versions differ from those it recorded). Runs
    of the same config into the same OUT take turns: a second one waits for the first, then reuses it.
    Without ground-truth poses the run is written but not scored. Bad input exits with code 2 before the
    work: a config that does not fit the tree, --out not writable, an empty or truncated scan (under 100
    points or 5 % of the median), frame numbers with gaps, non-rigid poses, times that do not increase; a
    scan the preprocessor empties stops the run naming its file and frame.
    """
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
