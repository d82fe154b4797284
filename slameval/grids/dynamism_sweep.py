"""The dynamism sweep: how SLAM error grows with the share of moving points, per preprocessor.

The same SimTown drive (its town, route, parked cars and scenario) at increasing moving-traffic densities
(simtown.TRAFFIC_DENSITIES names or numbers of movers per 100 m of road; "none", nothing moving, always
included as the reference), each density over several traffic seeds, every chosen preprocessor (and
Pure-Dynamic). Each density is an ordinary seeded comparison (slameval.grids.grid.grid_trials; the runs of
every density are dispatched together on the executor), so runs are reused and an interrupted sweep
resumes; a sweep with a failed run writes no sweep folder and raises executors.CellsFailed once the others
finished. The x of a density is its sequences' moving-point share MD% (mean over the seeds; the percent of
a scan's points on moving objects, from the labels, as in metadata.json's "dynamism"), the y each
preprocessor's mean ATE (m) with its sample sd.

Per preprocessor the crossing: the MD% at which its mean ATE first exceeds k x its mean ATE at density
"none", linearly interpolated between the two densities around it (slameval.grids.summary.first_crossing).

Outputs, written together in one atomic rename: OUT/SEQ/dynamism[-odometry][-firstN]-seeds-K-.../ with
dynamism.md (ATE per preprocessor and density, the crossings, the method), dynamism.csv (one row per density
x preprocessor: the compare cell's columns), dynamism-trials.csv (one row per run), dynamism.json and
dynamism.png.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

from pydantic import AfterValidator, BaseModel, Field

from scanio.errors import InputError
from scanio.kitti import normalize_sequence_id
from scanio.progress import Progress
from simtown.catalogue import (
    TRAFFIC_DENSITIES,
    non_negative_seeds,
    split_variant,
    traffic_density,
    variant_id,
)
from slameval.grids.cells import CELL_COLUMNS, CompareCell
from slameval.grids.executors import CellsFailed, ExecutorConfig
from slameval.grids.grid import grid_trials
from slameval.grids.paired_stats import method_text
from slameval.grids.rows import ROW_COLUMNS, CompareRow, failure_text
from slameval.grids.study_output import StudyFile, Table, study_document, study_folder, write_study
from slameval.grids.summary import first_crossing
from slameval.grids.trials import trial_sequences, with_reference
from slameval.output_folder import require_writable_folder
from slameval.preprocess import PreprocessorRows
from slameval.single_run.config import RunConfig
from slameval.single_run.inputs import check_names, open_run_sequence

REFERENCE_DENSITY = "none"
MD_FIELD = "moving_dynamic_pct"

MARKDOWN_FILE = "dynamism.md"
CSV_FILE = "dynamism.csv"
TRIALS_FILE = "dynamism-trials.csv"
JSON_FILE = "dynamism.json"
PLOT_FILE = "dynamism.png"


class DynamismSweepConfig(PreprocessorRows):
    """One dynamism sweep: the tree `slameval dynamism-sweep --config` reads."""

    densities: list[str] = Field(
        default_factory=lambda: list(TRAFFIC_DENSITIES),
        description="Moving-traffic densities: "
        + ", ".join(f"{name} ({value:g})" for name, value in TRAFFIC_DENSITIES.items())
        + " moving cars and pedestrians per 100 m of road, or numbers. none (nothing moving) is always run: "
        "each preprocessor's reference.",
    )
    traffic_seeds: Annotated[list[int], AfterValidator(non_negative_seeds)] = Field(
        default_factory=lambda: [0, 1, 2],
        min_length=1,
        description="Traffic seeds: each density runs once per seed K on <seq>-<density>[-t<K>].",
    )
    k: float = Field(
        2.0,
        gt=1.0,
        description="Crossing rule: a preprocessor's mean ATE first exceeds K (> 1) x its ATE at none.",
    )
    executor: ExecutorConfig = Field(default_factory=ExecutorConfig, description="Where the runs run.")
    run: RunConfig = Field(
        default_factory=RunConfig,
        description="The runs' settings; seq: a built-in SimTown drive (00-10, or a scenario such as "
        "05-platoon) whose town, route, parked cars and scenario are kept and whose moving traffic is set by "
        "densities; its preprocess name and seg are each run's own.",
    )


class DensityLevel(BaseModel):
    """One density of the sweep: its sequences and every preprocessor's cell over the seeds."""

    density: str = Field(description="the density as given (a name or a number)")
    movers_per_100m: float
    sequence: str = Field(description="the density's seed-0 sequence id")
    cells: list[CompareCell] = Field(description="the reference first")
    rows: list[CompareRow] = Field(description="every run")

    @property
    def md_pct(self) -> float:
        """MD%, the mean over the seeds (the sequences are the same for every preprocessor)."""
        spread = self.cells[0].values[MD_FIELD]
        if spread is None:
            raise InputError(f"sequence {self.sequence} has no labels: no moving-point share")
        return spread.mean


class Crossing(BaseModel):
    """Where one preprocessor's mean ATE first exceeds k x its mean ATE at density 'none'."""

    run: str = Field(description="run name")
    label: str
    reference_ate_m: float = Field(description="mean ATE at density 'none', m")
    threshold_ate_m: float = Field(description="k x reference_ate_m")
    md_pct: float | None = Field(description="MD% of the crossing, interpolated; None: never exceeded")
    between: tuple[str, str] | None = Field(description="the densities around the crossing")
    max_ratio: float = Field(description="largest mean ATE over the densities / reference_ate_m")


class DynamismSweepResult(BaseModel):
    """What a dynamism sweep produced."""

    config: DynamismSweepConfig
    levels: list[DensityLevel]
    crossings: list[Crossing]
    folder: Path
    markdown: Path
    figure: Path


def sweep_densities(densities: Sequence[str]) -> list[str]:
    """The densities to run, 'none' first, then by increasing movers per 100 m, each once; InputError for a
    bad one."""
    by_value: dict[float, str] = {traffic_density(REFERENCE_DENSITY): REFERENCE_DENSITY}
    for name in densities:
        by_value.setdefault(traffic_density(name), name)
    return [by_value[value] for value in sorted(by_value)]


def density_sequence(seq: str, density: str | None) -> str:
    """The seed-0 id of `seq`'s drive and scenario at `density` (None: the drive's own traffic)."""
    base, _, _, scenario = split_variant(seq)
    return normalize_sequence_id(variant_id(base, density, 0, scenario))


def crossing(levels: Sequence[DensityLevel], index: int, k: float) -> Crossing:
    """The crossing of the preprocessor of cell `index` (the same at every level)."""
    ate = [level.cells[index].values["ate_m"].mean for level in levels]  # type: ignore[union-attr]
    x = [level.md_pct for level in levels]
    threshold = k * ate[0]
    md = first_crossing(x, ate, threshold)
    above = next((i for i, y in enumerate(ate) if y > threshold), None)
    between = None if above is None or above == 0 else (levels[above - 1].density, levels[above].density)
    cell = levels[0].cells[index]
    return Crossing(
        run=cell.run,
        label=cell.label,
        reference_ate_m=ate[0],
        threshold_ate_m=threshold,
        md_pct=md,
        between=between,
        max_ratio=max(ate) / ate[0],
    )


def crossing_text(c: Crossing, k: float) -> str:
    """One crossing in words."""
    if c.md_pct is None:
        return f"{c.label}: never above {k:g} x its {c.reference_ate_m:.3f} m (largest {c.max_ratio:.2f} x)"
    where = "" if c.between is None else f", between {c.between[0]} and {c.between[1]}"
    return (
        f"{c.label}: ATE first above {k:g} x its {c.reference_ate_m:.3f} m at MD {c.md_pct:.1f}%{where} "
        f"(largest {c.max_ratio:.2f} x)"
    )


def _ate(cell: CompareCell) -> str:
    ate = cell.values["ate_m"]
    if ate is None:
        return "-"
    sd = "" if ate.sd is None else f" ± {ate.sd:.3f}"
    paired = cell.versus_reference
    if paired is None:
        return f"{ate.mean:.3f}{sd}"
    return f"{ate.mean:.3f}{sd} (×{paired.ratio:.2f}, {cell.verdict.split(' (')[0]})"


def _md(level: DensityLevel) -> str:
    spread = level.cells[0].values[MD_FIELD]
    sd = "" if spread is None or spread.sd is None else f" ± {spread.sd:.1f}"
    return f"{level.md_pct:.1f}{sd}"


def markdown_report(result: DynamismSweepResult) -> str:
    """The sweep as Markdown: mean ATE ± sd per preprocessor and density (verdict against Pure-Dynamic in
    brackets), MD% per density, the crossings, and the method."""
    levels, config = result.levels, result.config
    headers = [f"{lv.density} (MD {_md(lv)}%)" for lv in levels]
    lines = [
        "| ATE (m) | " + " | ".join(headers) + f" | {config.k:g} x 'none' reached at |",
        "|:---|" + "---:|" * (len(levels) + 1),
    ]
    for index, c in enumerate(result.crossings):
        reached = "never" if c.md_pct is None else f"MD {c.md_pct:.1f}%"
        lines.append(
            f"| {c.label} | " + " | ".join(_ate(lv.cells[index]) for lv in levels) + f" | {reached} |"
        )
    n = len(config.traffic_seeds)
    seeds = " ".join(map(str, config.traffic_seeds))
    notes = [
        "",
        *(f"- {crossing_text(c, config.k)}" for c in result.crossings),
        "",
        f"N = {n} traffic seeds ({seeds}) per density, one at none (nothing moves: every seed gives the same "
        f"scans); cells: mean ATE ± sample sd over the seeds, in "
        f"brackets the ATE ratio to Pure-Dynamic and the verdict; MD%: the share of a scan's points on "
        f"moving objects, mean ± sd over the seeds. Crossing: the MD% at which the mean ATE first exceeds "
        f"{config.k:g} x the mean ATE at density none, linearly interpolated. "
        f"Against Pure-Dynamic at the same density: {method_text()}.",
    ]
    return "\n".join(lines + notes) + "\n"


def sweep_folder(config: DynamismSweepConfig) -> Path:
    """OUT/SEQ/dynamism[-BACKEND][-odometry][-firstN]-seeds-K-... (SEQ: the drive and scenario, no density;
    study_output.study_folder)."""
    return study_folder(config.run, density_sequence(config.run.seq, None), "dynamism", config.traffic_seeds)


def _sweep_files(result: DynamismSweepResult) -> dict[str, StudyFile]:
    from slameval.figures.plots import dynamism_figure  # matplotlib is imported where figures are drawn

    config, levels = result.config, result.levels
    method = method_text()
    cells = [
        {"density": lv.density, "movers_per_100m": lv.movers_per_100m, **c.csv_row(method)}
        for lv in levels
        for c in lv.cells
    ]
    trials = [{"density": lv.density} | row.model_dump() for lv in levels for row in lv.rows]
    document = study_document(
        config=config.model_dump(mode="json"),
        crossings=[c.model_dump(mode="json") for c in result.crossings],
        levels=[lv.model_dump(mode="json") for lv in levels],
    )
    curves = {
        c.label: (
            [lv.cells[i].values["ate_m"].mean for lv in levels],  # type: ignore[union-attr]
            [lv.cells[i].values["ate_m"].sd or 0.0 for lv in levels],  # type: ignore[union-attr]
        )
        for i, c in enumerate(result.crossings)
    }
    n = len(config.traffic_seeds)
    system = "SLAM" if config.run.slam.loops.enabled else "odometry (no loop closure)"
    fig = dynamism_figure(
        title=f"SimTown {density_sequence(config.run.seq, None)}: {system} error as moving traffic grows "
        f"(mean ± sd over {n} traffic seeds per density, one at none)\ndashed: {config.k:g} x each "
        f"preprocessor's ATE with no moving traffic; x: where its mean ATE first exceeds that",
        md_pct=[lv.md_pct for lv in levels],
        curves=curves,
        thresholds={c.label: c.threshold_ate_m for c in result.crossings},
        crossings={c.label: c.md_pct for c in result.crossings},
        densities={f"{lv.density}\n{lv.movers_per_100m:g}/100 m": lv.md_pct for lv in levels},
        k=config.k,
    )
    return {
        MARKDOWN_FILE: markdown_report(result),
        CSV_FILE: Table(cells, ["density", "movers_per_100m", *CELL_COLUMNS]),
        TRIALS_FILE: Table(trials, ["density", *ROW_COLUMNS]),
        JSON_FILE: document,
        PLOT_FILE: fig,
    }


def run_dynamism_sweep(config: DynamismSweepConfig, progress: Progress | None = None) -> DynamismSweepResult:
    """Run (or reuse) every density x traffic seed x preprocessor, find each preprocessor's crossing and
    write the sweep folder (see the module docstring). Every sequence is opened (generated when missing,
    without --data) before the first run; InputError for a bad density, a sequence that is not a built-in
    SimTown id, or one without ground truth or labels; CellsFailed when runs failed (the others finished).
    `progress` hears of generation and of the runs done."""
    run = config.run
    require_writable_folder(run.out, "--out")
    densities = sweep_densities(config.densities)
    preprocessors = with_reference(config.variants(config.run.preprocess))
    check_names(run, preprocessors)
    for density in densities:
        for _, sid in trial_sequences(density_sequence(config.run.seq, density), config.traffic_seeds):
            sequence = open_run_sequence(run.model_copy(update={"seq": sid}), progress)
            if sequence.poses is None or not sequence.has_labels:
                raise InputError(f"{sequence.path}: a dynamism sweep needs ground-truth poses and labels")
    seqs = [density_sequence(config.run.seq, density) for density in densities]
    grid = grid_trials(seqs, preprocessors, run, config.traffic_seeds, config.executor, progress)
    rows = [row for trials in grid for row in trials.rows]
    failed = [failure_text(row) for row in rows if row.error is not None]
    if failed:
        raise CellsFailed(failed, len(rows))
    levels = [
        DensityLevel(
            density=density,
            movers_per_100m=traffic_density(density),
            sequence=seq,
            cells=trials.cells,
            rows=trials.rows,
        )
        for density, seq, trials in zip(densities, seqs, grid, strict=True)
    ]
    crossings = [crossing(levels, i, config.k) for i in range(len(levels[0].cells))]
    folder = sweep_folder(config)
    result = DynamismSweepResult(
        config=config,
        levels=levels,
        crossings=crossings,
        folder=folder,
        markdown=folder / MARKDOWN_FILE,
        figure=folder / PLOT_FILE,
    )
    write_study(folder, _sweep_files(result), together=True)
    return result
