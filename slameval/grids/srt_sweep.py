"""Corruption sweeps: how SLAM error grows as scans get worse, and where it crosses a threshold.

Two modes, each a list of levels, each level one ordinary run (slameval.evaluate) per trial with a corruption
preprocessor (slameval.preprocess), so finished points are reused and an interrupted sweep resumes. A
trial is one traffic seed K (the sequence's SimTown variant through other moving traffic,
simtown.traffic_variant) with corruption seed `seed` + K; without traffic seeds, one trial on the sequence
itself with `seed`. A level's values are the mean and sample sd over its trials; the threshold rule reads
the means:

- "noise": Gaussian noise of sigma metres on every coordinate of every point. For each level the mean
  Chamfer distance between corrupted and clean scans is measured on a seeded subsample of frames
  (dslr.metrics.chamfer_distance, squared; the reduction is configurable, default "mean": the sum of both
  directions' mean squared nearest-neighbour distances, m^2). The SLAM Reconstruction Threshold (SRT) is
  the Chamfer distance at which ATE first exceeds k x the clean (sigma 0) ATE, linearly interpolated
  between the two sweep points around the crossing.
- "static-fraction": keep a random fraction of each scan's static points (dynamic ones untouched). The
  threshold is the fraction kept below which ATE first exceeds k x the ATE with every point kept,
  interpolated the same way.

Outputs, written together in one atomic rename: OUT/SEQ/sweep-MODE[-odometry][-firstN][-seeds-K-...]/ with
sweep.csv (one row per level: N, means and sds), sweep-trials.csv (one row per trial), sweep.json (config,
threshold, levels, trials) and sweep.png (mean ATE against the corruption measure, sd as error bars,
threshold marked).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field

from dslr.metrics import Reduction
from scanio.errors import InputError
from scanio.progress import Progress
from simtown.catalogue import TrafficSeeds, traffic_variant
from slameval.grids.executors import CellFailure, CellsFailed, ExecutorConfig, run_cells
from slameval.grids.srt_chamfer import chamfer_column, chamfer_label, mean_corruption_chamfer
from slameval.grids.study_output import StudyFile, Table, study_document, study_folder, write_study
from slameval.grids.summary import field_spreads, first_crossing
from slameval.output_folder import require_writable_folder
from slameval.scoring.reconstruction_error import sample_frames
from slameval.single_run.config import RunConfig, absolute_paths
from slameval.single_run.evaluate import evaluate
from slameval.single_run.inputs import open_run_sequence, run_frames

SweepMode = Literal["noise", "static-fraction"]

DEFAULT_LEVELS: dict[str, tuple[float, ...]] = {
    "noise": (0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0),
    "static-fraction": (1.0, 0.9, 0.75, 0.5, 0.3, 0.2, 0.1),
}
# The uncorrupted level of each mode: the reference ATE, always run.
CLEAN_LEVEL: dict[str, float] = {"noise": 0.0, "static-fraction": 1.0}
CORRUPTION: dict[str, str] = {"noise": "gaussian-noise", "static-fraction": "static-subsample"}
LEVEL_COLUMN: dict[str, str] = {"noise": "sigma_m", "static-fraction": "static_fraction_kept"}

CSV_FILE = "sweep.csv"
TRIALS_FILE = "sweep-trials.csv"
JSON_FILE = "sweep.json"
PLOT_FILE = "sweep.png"


class SweepConfig(BaseModel):
    """One sweep: the tree `slameval srt-sweep --config` reads."""

    mode: SweepMode = Field(
        "noise",
        description="noise = Gaussian noise of sigma metres on every point (ATE vs Chamfer, the SRT); "
        "static-fraction = keep a random fraction of each scan's static points (needs labels).",
    )
    levels: list[float] | None = Field(
        None,
        description="Sweep levels: noise sigmas in metres (null: "
        f"{' '.join(f'{v:g}' for v in DEFAULT_LEVELS['noise'])}) or fractions of static points kept "
        f"(null: {' '.join(f'{v:g}' for v in DEFAULT_LEVELS['static-fraction'])}). The clean level "
        "(0 m / 1.0) is always run as the reference.",
    )
    k: float = Field(2.0, gt=1.0, description="Threshold rule: ATE first exceeds K (> 1) x the clean ATE.")
    chamfer_frames: int = Field(20, ge=1, description="Noise mode: frames sampled (seeded) for the Chamfer.")
    chamfer_reduction: Reduction = Field(
        "mean",
        description="Chamfer convention, squared nearest-neighbour distances in m², both directions added: "
        "mean = each direction averaged over its points; sum = summed (the paper's, grows with points).",
    )
    seed: int = Field(
        0,
        ge=0,
        description="Seed of the corruptions (a trial with traffic seed K uses seed + K) and of the Chamfer "
        "frame sample.",
    )
    traffic_seeds: TrafficSeeds = Field(
        None,
        description="Traffic seeds of each level's trials: each level runs once per seed K on the sequence's "
        "SimTown variant through other moving traffic. null: one trial on the sequence itself.",
    )
    marks: dict[str, float] = Field(
        default_factory=dict,
        description="Noise mode: name -> a preprocessor's measured Chamfer distance (same convention, m²), "
        "drawn as a vertical line on the figure.",
    )
    executor: ExecutorConfig = Field(
        default_factory=ExecutorConfig, description="Where the trials (level x traffic seed) run."
    )
    run: RunConfig = Field(
        default_factory=RunConfig,
        description="The runs' settings: the sweep's sequence, data, output folder, frames and SLAM; the "
        "preprocessor is each level's corruption (its dynamic_classes kept for static-fraction).",
    )


class SweepPoint(BaseModel):
    """One trial of one level of a sweep: its corruption measure and the run's scores (SLAM trajectory)."""

    level: float = Field(description="noise sigma (m) or fraction of static points kept")
    traffic_seed: int | None = Field(description="the trial's traffic seed; None: the sequence itself")
    corruption_seed: int = Field(description="seed of the trial's corruption")
    chamfer: float | None = Field(description="noise mode: mean Chamfer distance corrupted vs clean (m^2)")
    ate_m: float
    odometry_ate_m: float
    drift_m: float
    rpe_trans_m: float
    rpe_rot_deg: float
    closures: int = Field(description="loop closures accepted")
    wrong_closures: int = Field(description="accepted closures more than 1 m or 3 deg off the ground truth")
    run: Path = Field(description="the level's run directory")
    reused: bool = Field(description="the run directory existed and was reused")


# SweepPoint scores summarised per level (mean and sample sd over the trials).
AVERAGED = ("chamfer", "ate_m", "odometry_ate_m", "drift_m", "rpe_trans_m", "rpe_rot_deg", "closures")


class SweepLevel(BaseModel):
    """One level of a sweep over its trials: N, and the mean and sd of each AVERAGED score."""

    level: float = Field(description="noise sigma (m) or fraction of static points kept")
    n: int = Field(description="number of trials")
    mean: dict[str, float | None] = Field(description="AVERAGED score -> mean over the trials (None: none)")
    sd: dict[str, float | None] = Field(description="AVERAGED score -> sample sd (None: one trial or none)")
    wrong_closures: int = Field(description="accepted closures more than 1 m off the ground truth, summed")

    @property
    def ate_m(self) -> float:
        """The mean ATE (m)."""
        return self.mean["ate_m"]  # type: ignore[return-value]

    @property
    def chamfer(self) -> float | None:
        """The mean Chamfer distance (m^2; None outside noise mode)."""
        return self.mean["chamfer"]


def summarise_level(trials: Sequence[SweepPoint]) -> SweepLevel:
    """A level's trials (all of one level) as their mean and sd."""
    spreads = field_spreads(trials, AVERAGED)
    return SweepLevel(
        level=trials[0].level,
        n=len(trials),
        mean={field: None if s is None else s.mean for field, s in spreads.items()},
        sd={field: None if s is None else s.sd for field, s in spreads.items()},
        wrong_closures=sum(t.wrong_closures for t in trials),
    )


class Threshold(BaseModel):
    """Where the ATE curve crosses k x its clean value."""

    rule: str = Field(description="the rule, in words")
    reference_ate_m: float = Field(description="ATE of the clean level, metres")
    threshold_ate_m: float = Field(description="k x reference_ate_m")
    value: float | None = Field(description="noise: Chamfer (m^2), the SRT; static-fraction: fraction kept")
    crossed: bool = Field(description="False: ATE never exceeds the threshold over the swept levels")


class SweepResult(BaseModel):
    """What a sweep produced."""

    config: SweepConfig
    levels: list[SweepLevel]
    points: list[SweepPoint] = Field(description="every trial, level by level, in seed order")
    threshold: Threshold
    folder: Path
    csv: Path
    trials_csv: Path
    figure: Path


def sweep_levels(config: SweepConfig) -> list[float]:
    """The levels to run, clean one first, then increasingly corrupted; InputError for out-of-range ones."""
    levels = set(DEFAULT_LEVELS[config.mode] if config.levels is None else config.levels)
    if config.mode == "noise":
        bad = [v for v in levels if not v >= 0.0]
        if bad:
            raise InputError(f"--levels: noise sigmas must be >= 0 m, got {bad[0]}")
    else:
        bad = [v for v in levels if not 0.0 <= v <= 1.0]
        if bad:
            raise InputError(f"--levels: fractions of static points kept must be in [0, 1], got {bad[0]}")
    levels.add(CLEAN_LEVEL[config.mode])
    return sorted(levels, reverse=config.mode == "static-fraction")


def trial_seeds(config: SweepConfig) -> list[int | None]:
    """The traffic seeds of each level's trials ([None]: one trial on the sequence itself)."""
    return [None] if config.traffic_seeds is None else list(config.traffic_seeds)


def trial_sequence(config: SweepConfig, traffic_seed: int | None) -> str:
    """The sequence of one trial: `seq` itself, or its variant through the traffic of `traffic_seed`."""
    return config.run.seq if traffic_seed is None else traffic_variant(config.run.seq, traffic_seed)


def level_run_config(config: SweepConfig, level: float, traffic_seed: int | None = None) -> RunConfig:
    """The run of one trial of a sweep level: the mode's corruption preprocessor at `level`, seeded with
    `seed` + the traffic seed, on the trial's sequence."""
    preprocess = config.run.preprocess.model_copy(
        update={
            "name": CORRUPTION[config.mode],
            "corruption_seed": config.seed + (traffic_seed or 0),
            ("noise_sigma_m" if config.mode == "noise" else "static_keep_fraction"): level,
        }
    )
    return config.run.model_copy(
        update={"seq": trial_sequence(config, traffic_seed), "preprocess": preprocess}
    )


def run_trial(
    config: SweepConfig, level: float, traffic_seed: int | None, progress: Progress | None = None
) -> SweepPoint:
    """Run (or reuse) one trial of a sweep level and score it; in noise mode also measure its Chamfer
    distance. `progress` hears of the run's frames."""
    run_config = level_run_config(config, level, traffic_seed)
    outcome = evaluate(run_config, progress)
    slam, odometry = outcome.metrics.slam, outcome.metrics.odometry
    if slam is None or odometry is None:
        raise InputError(f"{outcome.path}: the run has no scores ({outcome.metrics.no_score_reason})")
    chamfer = None
    if config.mode == "noise" and level == CLEAN_LEVEL["noise"]:
        chamfer = 0.0  # the clean scans themselves
    elif config.mode == "noise":
        sequence = open_run_sequence(run_config)
        frames = sample_frames(outcome.metrics.frames, config.chamfer_frames, config.seed)
        scans = (sequence[i] for i in frames)
        chamfer = mean_corruption_chamfer(scans, run_config.preprocess, config.chamfer_reduction)
    return SweepPoint(
        level=level,
        traffic_seed=traffic_seed,
        corruption_seed=run_config.preprocess.corruption_seed,
        chamfer=chamfer,
        ate_m=slam.ate_m,
        odometry_ate_m=odometry.ate_m,
        drift_m=slam.drift_m,
        rpe_trans_m=slam.rpe_trans_m,
        rpe_rot_deg=slam.rpe_rot_deg,
        closures=outcome.metrics.closures_accepted,
        wrong_closures=outcome.metrics.closures_wrong or 0,
        run=outcome.path,
        reused=outcome.reused,
    )


def trial_text(config: SweepConfig, level: float, traffic_seed: int | None) -> str:
    """A trial in words: 'sigma_m 0.3, traffic seed 1'."""
    seed = "" if traffic_seed is None else f", traffic seed {traffic_seed}"
    return f"{LEVEL_COLUMN[config.mode]} {level:g}{seed}"


def estimate_threshold(points: Sequence[SweepLevel], mode: SweepMode, k: float) -> Threshold:
    """The threshold rule on a sweep's levels (mean ATEs; clean level first, as `sweep_levels` orders
    them)."""
    reference = points[0].ate_m
    limit = k * reference
    ate = [p.ate_m for p in points]
    if mode == "noise":
        x = [p.chamfer if p.chamfer is not None else float("nan") for p in points]
        rule = (
            f"SRT: the Chamfer distance at which ATE first exceeds {k:g} x the clean ATE "
            f"({reference:.3f} m), linearly interpolated between sweep points"
        )
    else:
        x = [p.level for p in points]
        rule = (
            f"the fraction of static points kept below which ATE first exceeds {k:g} x the ATE with every "
            f"point kept ({reference:.3f} m), linearly interpolated between sweep points"
        )
    value = first_crossing(x, ate, limit)
    return Threshold(
        rule=rule, reference_ate_m=reference, threshold_ate_m=limit, value=value, crossed=value is not None
    )


def sweep_folder(config: SweepConfig) -> Path:
    """OUT/SEQ/sweep-MODE[-BACKEND][-odometry][-firstN][-seeds-K-...] (study_output.study_folder)."""
    return study_folder(config.run, config.run.seq, f"sweep-{config.mode}", config.traffic_seeds)


SCORES = ("ate_m", "odometry_ate_m", "drift_m", "rpe_trans_m", "rpe_rot_deg", "closures")


def _levels_table(levels: Sequence[SweepLevel], config: SweepConfig) -> Table:
    """sweep.csv: per level N, each score's mean and sample sd (empty for one trial), wrong closures
    summed."""
    noise = config.mode == "noise"
    scores = [("chamfer", chamfer_column(config.chamfer_reduction))] if noise else []
    scores += [(score, score) for score in SCORES]
    columns = [LEVEL_COLUMN[config.mode], "n", *(c for _, name in scores for c in (name, f"{name}_sd"))]
    rows = []
    for level in levels:
        row: dict[str, float | int | None] = {LEVEL_COLUMN[config.mode]: level.level, "n": level.n}
        for field, name in scores:
            row[name], row[f"{name}_sd"] = level.mean[field], level.sd[field]
        rows.append(row | {"wrong_closures": level.wrong_closures})
    return Table(rows, [*columns, "wrong_closures"])


def _trials_table(points: Sequence[SweepPoint], config: SweepConfig) -> Table:
    """sweep-trials.csv: one row per trial, its run directory relative to the output folder (SEQ/NAME)."""
    chamfer = [chamfer_column(config.chamfer_reduction)] if config.mode == "noise" else []
    columns = [LEVEL_COLUMN[config.mode], "traffic_seed", "corruption_seed", *chamfer, *SCORES]
    rows = [
        {
            LEVEL_COLUMN[config.mode]: p.level,
            **dict.fromkeys(chamfer, p.chamfer),
            **p.model_dump(include={"traffic_seed", "corruption_seed", *SCORES, "wrong_closures"}),
            "run": f"{p.run.parent.name}/{p.run.name}",
        }
        for p in points
    ]
    return Table(rows, [*columns, "wrong_closures", "run"])


def _crossing_label(config: SweepConfig, threshold: Threshold) -> str | None:
    if threshold.value is None:
        return None
    if config.mode == "noise":
        return f"SRT: CD = {threshold.value:.3g} m²"
    return f"ATE > {config.k:g} x clean below {threshold.value:.2f} kept"


def _sweep_files(result: SweepResult) -> dict[str, StudyFile]:
    from slameval.figures.plots import sweep_figure  # matplotlib is imported where figures are drawn

    config, levels, threshold = result.config, result.levels, result.threshold
    document = study_document(
        config=config.model_dump(mode="json"),
        threshold=threshold.model_dump(mode="json"),
        levels=[level.model_dump(mode="json") for level in levels],
        trials=[p.model_dump(mode="json") for p in result.points],
    )
    noise = config.mode == "noise"
    n = levels[0].n
    trials = f", mean ± sd over {n} traffic seeds" if config.traffic_seeds is not None else ""
    fig = sweep_figure(
        title=f"sequence {config.run.seq}: ATE under {'Gaussian noise' if noise else 'static-point deletion'}"
        + trials,
        x=[level.chamfer if noise else level.level for level in levels],
        ate=[level.ate_m for level in levels],
        ate_sd=[level.sd["ate_m"] or 0.0 for level in levels] if n > 1 else None,
        xlabel=chamfer_label(config.chamfer_reduction) if noise else "fraction of static points kept",
        threshold_ate=threshold.threshold_ate_m,
        crossing=threshold.value,
        crossing_label=_crossing_label(config, threshold),
        marks=config.marks if noise else {},
        reverse_x=not noise,
    )
    return {
        CSV_FILE: _levels_table(levels, config),
        TRIALS_FILE: _trials_table(result.points, config),
        JSON_FILE: document,
        PLOT_FILE: fig,
    }


def run_sweep(
    config: SweepConfig, report: Callable[[SweepPoint], None] | None = None, progress: Progress | None = None
) -> SweepResult:
    """Run every trial of every level of the sweep on `config.executor`, estimate the threshold and write
    the sweep folder. `report(point)` is called as each trial finishes (in completion order); `progress`
    hears of SimTown sequences generated on first use and of the trials done.

    The workers end with this process (slameval.grids.executors); trials already finished stay published as
    runs, and a rerun reuses them. A trial that fails (its run raised, or has no scores) does not stop the
    others: once they finished, CellsFailed names the failed ones, and no sweep folder is written.

    InputError for a bad level, an unknown sequence, a sequence without ground-truth poses, or (in
    static-fraction mode) one without labels. A built-in SimTown sequence (and each traffic variant) is
    generated first if missing.
    """
    levels = sweep_levels(config)
    require_writable_folder(config.run.out, "--out")
    frames: dict[int | None, int] = {}  # the frames of each traffic seed's trials
    for seed in trial_seeds(config):  # every trial's sequence checked (or generated) before the work
        trial = config.run.model_copy(update={"seq": trial_sequence(config, seed)})
        sequence = open_run_sequence(trial, progress)
        frames[seed] = run_frames(trial, sequence)
        if sequence.poses is None:
            raise InputError(
                f"{sequence.path}: sequence {sequence.seq} has no ground-truth poses; a sweep needs ATE"
            )
        if config.mode == "static-fraction" and not sequence.has_labels:
            raise InputError(
                f"{sequence.path}: sequence {sequence.seq} has no labels, which the static-fraction "
                "sweep needs to tell static points from dynamic ones"
            )
    trials = [(level, seed) for level in levels for seed in trial_seeds(config)]
    portable = config.model_copy(update={"run": absolute_paths(config.run)})

    def finished(index: int, outcome: SweepPoint | CellFailure) -> None:
        if report is not None and isinstance(outcome, SweepPoint):
            report(outcome)

    cells = [(portable, *trial) for trial in trials]
    trial_frames = [frames[seed] for _, seed in trials]
    outcomes = run_cells(run_trial, cells, config.executor, finished, progress, frames=trial_frames)
    failed = [
        f"{trial_text(config, *trial)}: {outcome.error}"
        for trial, outcome in zip(trials, outcomes, strict=True)
        if isinstance(outcome, CellFailure)
    ]
    if failed:
        raise CellsFailed(failed, len(trials))
    points: list[SweepPoint] = outcomes
    summaries = [summarise_level([p for p in points if p.level == level]) for level in levels]
    threshold = estimate_threshold(summaries, config.mode, config.k)
    folder = sweep_folder(config)
    result = SweepResult(
        config=config,
        levels=summaries,
        points=points,
        threshold=threshold,
        folder=folder,
        csv=folder / CSV_FILE,
        trials_csv=folder / TRIALS_FILE,
        figure=folder / PLOT_FILE,
    )
    write_study(folder, _sweep_files(result), together=True)
    return result
