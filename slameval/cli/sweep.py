"""`slameval srt-sweep`: ATE under growing Gaussian noise (the SRT) or static-point deletion."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from dslr.metrics import Reduction
from scanio.errors import InputError
from scanio.progress import ProgressBars
from slameval import rundir
from slameval.cli.app import app
from slameval.cli.options import (
    DataOption,
    DynamicClassesOption,
    ForceOption,
    FramesOption,
    MultiValueCommand,
    NoLoopClosureOption,
    OutOption,
    SeedsOption,
    SeqOption,
    TrafficSeedsOption,
    chosen_seeds,
)
from slameval.sweeps import (
    DEFAULT_LEVELS,
    LEVEL_COLUMN,
    SweepConfig,
    SweepLevel,
    SweepMode,
    SweepPoint,
    SweepResult,
    chamfer_column,
    default_jobs,
    marks_from_dslr_report,
    run_sweep,
)


class SweepCommand(MultiValueCommand):
    """--levels, --mark and --traffic-seeds take several space-separated values."""

    multi_value_options = ("--levels", "--mark", "--traffic-seeds")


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
        title=f"sequence {config.seq}, {config.mode} sweep ({result.points[0].run.name} ...), {trials}"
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
def srt_sweep(
    seq: SeqOption = "05",
    mode: Annotated[
        SweepMode,
        typer.Option(
            "--mode",
            help="noise = Gaussian noise of sigma metres on every point (ATE vs Chamfer, the SRT); "
            "static-fraction = keep a random fraction of each scan's static points (needs labels).",
        ),
    ] = "noise",
    levels: Annotated[
        list[float] | None,
        typer.Option(
            "--levels",
            help="Sweep levels, several space-separated: noise sigmas in metres (default "
            f"{' '.join(f'{v:g}' for v in DEFAULT_LEVELS['noise'])}) or fractions of static points kept "
            f"(default {' '.join(f'{v:g}' for v in DEFAULT_LEVELS['static-fraction'])}). The clean level "
            "(0 m / 1.0) is always run as the reference.",
            show_default=False,
        ),
    ] = None,
    jobs: Annotated[
        int,
        typer.Option(
            "--jobs",
            min=1,
            help="Sweep trials (level x traffic seed) run in parallel (processes). Default: CPU count.",
        ),
    ] = default_jobs(),
    frames: FramesOption = None,
    data: DataOption = None,
    out: OutOption = Path("runs"),
    force: ForceOption = False,
    mark: Annotated[
        list[str] | None,
        typer.Option(
            "--mark",
            help="Noise mode: NAME=CD, several space-separated, a preprocessor's measured Chamfer distance "
            "(same convention as --chamfer, m²) drawn as a vertical line on the figure.",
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
    k: Annotated[
        float,
        typer.Option("--k", help="Threshold rule: ATE first exceeds K (> 1) x the clean ATE."),
    ] = 2.0,
    chamfer: Annotated[
        Reduction,
        typer.Option(
            "--chamfer",
            help="Chamfer convention, squared nearest-neighbour distances in m², both directions added: "
            "mean = each direction averaged over its points; sum = summed (the paper's, grows with points).",
        ),
    ] = "mean",
    chamfer_frames: Annotated[
        int,
        typer.Option("--chamfer-frames", min=1, help="Noise mode: frames sampled (seeded) for the Chamfer."),
    ] = 20,
    seed: Annotated[
        int,
        typer.Option(
            "--seed",
            help="Seed of the corruptions (a trial with traffic seed K uses --seed + K) and of the Chamfer "
            "frame sample.",
        ),
    ] = 0,
    traffic_seeds: TrafficSeedsOption = None,
    seeds: SeedsOption = None,
    dynamic_classes: DynamicClassesOption = "movable",
    no_loop_closure: NoLoopClosureOption = False,
) -> None:
    """Sweep a corruption over levels, one resumable run per level, and find where ATE crosses K x clean.

    Noise mode: the SLAM Reconstruction Threshold (SRT), the Chamfer distance at which ATE first exceeds
    K x the clean ATE (linearly interpolated). Static-fraction mode: the fraction of static points kept
    below which ATE first exceeds K x. Writes OUT/SEQ/sweep-MODE[-odometry][-firstN]/ (sweep.csv,
    sweep.json, sweep.png) atomically; finished runs are reused (--force recomputes). With --traffic-seeds
    or --seeds every level runs once per traffic seed K (the drive through other moving traffic, corruption
    seed --seed + K): the table, sweep.csv and the curve give the mean ± sd over the seeds (error bars), the
    threshold rule reads the means, sweep-trials.csv holds every trial. The --jobs worker
    processes end with the sweep (Ctrl-C, kill, kill -9); a rerun resumes from the finished levels. Bad
    input exits 2.
    """
    if k <= 1.0:
        raise InputError(f"--k {k:g}: the threshold factor must be above 1")
    config = SweepConfig(
        mode=mode,
        levels=levels or None,
        jobs=jobs,
        seq=seq,
        data=data,
        out=out,
        frames=frames,
        force=force,
        k=k,
        chamfer_frames=chamfer_frames,
        chamfer_reduction=chamfer,
        seed=seed,
        traffic_seeds=chosen_seeds(traffic_seeds, seeds),
        dynamic_classes=dynamic_classes,
        loop_closure=not no_loop_closure,
        marks=_marks(marks_from, chamfer) | parse_marks(mark or []),
    )
    stderr = Console(stderr=True)

    def report(point: SweepPoint) -> None:
        how = "reused" if point.reused else "ran"
        trial = "" if point.traffic_seed is None else f", traffic seed {point.traffic_seed}"
        stderr.print(
            f"{LEVEL_COLUMN[mode]} {point.level:g}{trial}: ATE {point.ate_m:.3f} m ({how} {point.run})"
        )

    with ProgressBars(stderr) as progress:
        result = run_sweep(config, report, progress)
    console = Console()
    console.print(sweep_table(result))
    console.print(threshold_line(result))
    stderr.print(f"sweep: {result.csv}, {result.trials_csv}, {result.figure}")
