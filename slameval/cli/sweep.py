"""`slameval srt-sweep`: ATE under growing Gaussian noise (the SRT) or static-point deletion."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from configtree import FieldFlag, MultiValueCommand, prefixed, tree_command
from dslr.metrics import Reduction
from scanio.errors import InputError
from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import EXECUTOR_FLAGS, RUN_FLAGS, SEED_FLAGS
from slameval.grids.srt_chamfer import chamfer_column, marks_from_dslr_report
from slameval.grids.srt_sweep import SweepConfig, SweepLevel, SweepPoint, SweepResult, run_sweep, trial_text
from slameval.single_run import rundir

SWEEP_FLAGS = (
    FieldFlag("--seq", "run.seq", aliases=("-s",)),
    FieldFlag("--backend", "run.slam.odometry.backend"),
    FieldFlag("--mode", "mode"),
    FieldFlag("--levels", "levels"),
    FieldFlag("--k", "k"),
    FieldFlag("--chamfer", "chamfer_reduction"),
    FieldFlag("--chamfer-frames", "chamfer_frames"),
    FieldFlag("--seed", "seed"),
    *SEED_FLAGS,
    *EXECUTOR_FLAGS,
    *prefixed("run", RUN_FLAGS),
)


class SweepCommand(MultiValueCommand):
    """--levels, --mark and --traffic-seeds take several space-separated values."""

    multi_value_options = ("--levels", "--mark", "--traffic-seeds", "--set")


def parse_marks(marks: list[str]) -> dict[str, float]:
    """NAME=CD pairs as a dict; InputError for a malformed one."""
    parsed: dict[str, float] = {}
    for mark in marks:
        name, sep, value = mark.rpartition("=")
        try:
            if not sep or not name:
                raise ValueError
            parsed[name] = float(value)
        except ValueError:
            raise InputError(f"--mark {mark!r}: expected NAME=CD, e.g. dslr-seg=0.05") from None
    return parsed


def _marks(report: Path | None, chamfer: Reduction) -> dict[str, float]:
    if report is None:
        return {}
    if chamfer != "mean":
        raise InputError(f"--marks-from {report}: its Chamfers use the mean convention; use --chamfer mean")
    return marks_from_dslr_report(rundir.read_json(report), str(report))


def _mean_sd(level: SweepLevel, field: str, fmt: str) -> str:
    mean, sd = level.mean[field], level.sd[field]
    if mean is None:
        return "-"
    return format(mean, fmt) if sd is None else f"{format(mean, fmt)} ± {format(sd, fmt)}"


def sweep_table(result: SweepResult) -> Table:
    """One row per level: N, the corruption measure and the SLAM scores (mean ± sd over the trials)."""
    config = result.config
    noise = config.mode == "noise"
    trials = "one trial per level" if config.traffic_seeds is None else "mean ± sd over the traffic seeds"
    table = Table(
        title=f"sequence {config.run.seq}, {config.mode} sweep ({result.points[0].run.name} ...), {trials}"
    )
    headers = ["sigma (m)", f"CD {config.chamfer_reduction} (m²)"] if noise else ["static kept"]
    headers += ["N", "ATE (m)", "ATE odom. (m)", "drift (m)", "RPE trans (m)", "RPE rot (deg)", "closures"]
    for header in [*headers, "wrong"]:
        table.add_column(header, justify="right")
    scores = [("ate_m", ".3f"), ("odometry_ate_m", ".3f"), ("drift_m", ".3f"), ("rpe_trans_m", ".4f")]
    scores += [("rpe_rot_deg", ".4f"), ("closures", ".1f")]
    for level in result.levels:
        cells = [f"{level.level:g}", *([_mean_sd(level, "chamfer", ".4g")] if noise else []), str(level.n)]
        cells += [_mean_sd(level, field, fmt) for field, fmt in scores]
        table.add_row(*cells, str(level.wrong_closures))
    return table


def threshold_line(result: SweepResult) -> str:
    """The threshold, its rule, or that the curve never crosses; where each --mark falls against the SRT."""
    t, config = result.threshold, result.config
    if config.mode == "noise":
        found = f"SRT = {t.value:.4g} m² ({chamfer_column(config.chamfer_reduction)})" if t.crossed else None
    else:
        found = f"ATE exceeds {config.k:g} x below {t.value:.3f} of static points kept" if t.crossed else None
    if found is None:
        found = f"no crossing: ATE stays at or below {t.threshold_ate_m:.3f} m over the swept levels"
    lines = [found, f"  rule: {t.rule}"]
    for name, cd in config.marks.items() if config.mode == "noise" else ():
        if t.value is None:
            side = "no SRT to compare with"
        else:
            side = "below the SRT" if cd < t.value else "at or above the SRT"
        lines.append(f"  {name}: CD {cd:.4g} m², {side}")
    return "\n".join(lines)


@app.command("srt-sweep", cls=SweepCommand)
@tree_command(SweepConfig, SWEEP_FLAGS)
def srt_sweep(
    config: SweepConfig,
    mark: Annotated[
        list[str] | None,
        typer.Option(
            "--mark",
            help="Noise mode: NAME=CD, several space-separated, added to the tree's marks "
            f"({SweepConfig.model_fields['marks'].description})",
            show_default=False,
        ),
    ] = None,
    marks_from: Annotated[
        Path | None,
        typer.Option(
            "--marks-from",
            help="Noise mode: a `dslr eval --json` report; each method's chamfer_m2 is marked like --mark "
            "(needs --chamfer mean; --mark overrides a method of the same name).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Sweep a corruption over levels, one resumable run per level, and find where ATE crosses K x clean.

    The sweep is the config tree (`slameval config dump srt-sweep`): the defaults, then --config FILE, then
    the flags, then --set. Noise mode: the SLAM Reconstruction Threshold (SRT), the Chamfer distance at
    which ATE first exceeds K x the clean ATE (linearly interpolated). Static-fraction mode: the fraction of
    static points kept below which ATE first exceeds K x. Writes OUT/SEQ/sweep-MODE[-odometry][-firstN]/
    (sweep.csv, sweep.json, sweep.png) atomically; finished runs are reused (--force recomputes). With
    --traffic-seeds or --seeds every level runs once per traffic seed K (the drive through other moving
    traffic, corruption seed --seed + K): the table, sweep.csv and the curve give the mean ± sd over the
    seeds (error bars), the threshold rule reads the means, sweep-trials.csv holds every trial. The trials go
    to --executor: local (--jobs processes) or ray (--address); its workers end with the sweep (Ctrl-C,
    kill, kill -9), and a rerun resumes from the finished trials. A trial that fails does not stop the
    others; then no sweep folder is written and the command exits 1. Bad input exits 2.
    """
    marks = config.marks | _marks(marks_from, config.chamfer_reduction) | parse_marks(mark or [])
    config = config.model_copy(update={"marks": marks})
    stderr = Console(stderr=True)

    def report(point: SweepPoint) -> None:
        how = "reused" if point.reused else "ran"
        trial = trial_text(config, point.level, point.traffic_seed)
        stderr.print(f"{trial}: ATE {point.ate_m:.3f} m ({how} {point.run})")

    with ProgressBars(stderr) as progress:
        result = run_sweep(config, report, progress)
    console = Console()
    console.print(sweep_table(result))
    console.print(threshold_line(result))
    stderr.print(f"sweep: {result.csv}, {result.trials_csv}, {result.figure}")
