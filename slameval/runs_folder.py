"""What a folder of results holds, read from its machine-readable files: the input of the HTML report.

Found at any depth under the folder (hidden folders, such as the `.NAME.partial-*` of unfinished writers,
left out):

- comparisons: a folder with compare.csv (`slameval compare`): its cells (CompareCell.from_csv_row), its
  trials (compare-runs.csv), the method note, and the PNGs of its sequence folders (SEQ/compare-ate.png,
  SEQ/compare.png);
- SRT sweeps: a folder with sweep.json (`slameval srt-sweep`), and its PNGs (sweep.png);
- dynamism sweeps: a folder with dynamism.json (`slameval dynamism-sweep`), and its PNGs (dynamism.png);
- runs: a folder with metrics.json and config.json (slameval.single_run.rundir), its metrics flattened
  to dotted names (slam.ate_m), and its PNGs (trajectory.png);
- reconstruction reports: any other JSON file with a `dslr eval --json` report's table (method -> scores);
- every other PNG, as a figure of its own.

A file that cannot be read as what its name says, or a run folder whose metrics.json or config.json cannot,
is left out, with the reason in `RunsFolder.skipped`.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Field, ValidationError

from scanio.errors import InputError
from scanio.progress import Progress
from slameval.grids import dynamism_sweep, srt_sweep
from slameval.grids.cells import CompareCell
from slameval.grids.dynamism_sweep import Crossing, DensityLevel
from slameval.grids.rows import CompareRow
from slameval.grids.srt_sweep import SweepLevel, Threshold
from slameval.single_run import rundir
from slameval.single_run.results import RunMetrics

COMPARE_CSV = "compare.csv"
COMPARE_RUNS_CSV = "compare-runs.csv"
# Known result files; any other JSON file is tried as a `dslr eval --json` report.
RESULT_JSON = {rundir.METRICS_FILE, rundir.CONFIG_FILE, srt_sweep.JSON_FILE, dynamism_sweep.JSON_FILE}
# Trial columns of compare-runs.csv files written before their rename, by their present name.
RENAMED_ROW_COLUMNS = {"preprocessor": "run"}


class Figure(BaseModel):
    """A PNG file: where it is (relative to the folder read) and its bytes."""

    path: Path
    png: bytes


class ComparisonResult(BaseModel):
    """One `slameval compare` output folder."""

    folder: Path = Field(description="relative to the folder read")
    cells: list[CompareCell]
    rows: list[CompareRow] = Field(description="every trial (compare-runs.csv; empty when it is missing)")
    method: str = Field(description="how the cells compare with the reference (compare.csv's method)")
    figures: list[Figure] = Field(description="the PNGs of its sequence folders")


class SrtSweepResult(BaseModel):
    """One `slameval srt-sweep` output folder (sweep.json)."""

    folder: Path
    config: dict[str, Any] = Field(description="the sweep's config tree (SweepConfig, as recorded)")
    threshold: Threshold
    levels: list[SweepLevel]
    figures: list[Figure]


class DynamismSweepFiles(BaseModel):
    """One `slameval dynamism-sweep` output folder (dynamism.json)."""

    folder: Path
    config: dict[str, Any] = Field(description="the sweep's config tree (DynamismSweepConfig, as recorded)")
    levels: list[DensityLevel]
    crossings: list[Crossing]
    figures: list[Figure]


class ReconstructionReport(BaseModel):
    """A `dslr eval --json` report."""

    path: Path
    table: dict[str, dict[str, float]] = Field(description="method -> score name -> value")
    extra: dict[str, Any] = Field(description="the report's other entries (frames, discriminator, lqi ...)")


class RunResult(BaseModel):
    """One run directory."""

    folder: Path
    metrics: dict[str, Any] = Field(description="metrics.json's values by dotted name (slam.ate_m)")
    figures: list[Figure]


class RunsFolder(BaseModel):
    """Everything found under one folder of results (see the module docstring)."""

    root: Path
    comparisons: list[ComparisonResult] = Field(default_factory=list)
    srt_sweeps: list[SrtSweepResult] = Field(default_factory=list)
    dynamism_sweeps: list[DynamismSweepFiles] = Field(default_factory=list)
    reconstruction: list[ReconstructionReport] = Field(default_factory=list)
    runs: list[RunResult] = Field(default_factory=list)
    figures: list[Figure] = Field(default_factory=list, description="PNGs that belong to none of the above")
    skipped: list[str] = Field(default_factory=list, description="'PATH: why' for each file left out")


def flat_leaves(content: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The scalar leaves of nested mappings by dotted name ({"slam": {"ate_m": 1}} -> {"slam.ate_m": 1});
    lists are left out."""
    leaves: dict[str, Any] = {}
    for key, value in content.items():
        if isinstance(value, Mapping):
            leaves |= flat_leaves(value, f"{prefix}{key}.")
        elif not isinstance(value, list):
            leaves[f"{prefix}{key}"] = value
    return leaves


def _why(err: Exception) -> str:
    """An error in one line: a validation error's first problem and where, else the error's type and text."""
    if isinstance(err, ValidationError):
        first = err.errors()[0]
        return f"{'.'.join(map(str, first['loc']))}: {first['msg']}"
    return f"{type(err).__name__}: {err}"


def _is_result_file(name: str) -> bool:
    return name.endswith((".csv", ".json", ".png"))


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


def _trial(row: Mapping[str, str]) -> CompareRow:
    renamed = {RENAMED_ROW_COLUMNS.get(column, column): value or None for column, value in row.items()}
    return CompareRow.model_validate(renamed)


def _folders(root: Path) -> Iterator[tuple[Path, list[str]]]:
    """(folder, its file names) of every folder under `root`, hidden ones left out, in sorted order."""
    for folder, subfolders, files in os.walk(root):
        subfolders[:] = sorted(d for d in subfolders if not d.startswith("."))
        yield Path(folder), sorted(f for f in files if not f.startswith("."))


def read_runs_folder(root: Path, progress: Progress | None = None) -> RunsFolder:
    """Everything under `root` (see the module docstring); InputError when `root` is not a folder or holds
    no result files (no CSV, JSON or PNG file at any depth).

    `progress` hears of each folder read ("reading ROOT")."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: {'not a folder' if root.exists() else 'no such folder'}")
    folders = [(folder, names) for folder, names in _folders(root) if any(map(_is_result_file, names))]
    if not folders:
        raise InputError(f"{root}: no results in it (no compare.csv, sweep.json, metrics.json, PNG ...)")
    found = RunsFolder(root=root)
    claimed: set[Path] = set()  # PNGs that belong to a comparison, sweep or run

    def figures(folder: Path, names: list[str]) -> list[Figure]:
        pngs = [folder / name for name in names if name.endswith(".png")]
        claimed.update(pngs)
        return [Figure(path=png.relative_to(root), png=png.read_bytes()) for png in pngs]

    def skip(path: Path, why: str) -> None:
        found.skipped.append(f"{path.relative_to(root)}: {why}")

    for done, (folder, names) in enumerate(folders):
        if progress is not None:
            progress(f"reading {root}", done, len(folders))
        relative = folder.relative_to(root)
        if rundir.METRICS_FILE in names:
            try:
                metrics = _run_metrics(folder, names)
            except InputError as err:
                skip(folder, str(err))
            else:
                found.runs.append(
                    RunResult(folder=relative, metrics=flat_leaves(metrics), figures=figures(folder, names))
                )
        if COMPARE_CSV in names:
            try:
                cells = [CompareCell.from_csv_row(row) for row in _read_csv(folder / COMPARE_CSV)]
                methods = {row.get("method", "") for row in _read_csv(folder / COMPARE_CSV)}
                runs_csv = folder / COMPARE_RUNS_CSV
                rows = [_trial(row) for row in _read_csv(runs_csv)] if runs_csv.is_file() else []
            except (KeyError, ValueError, ValidationError) as err:
                skip(folder / COMPARE_CSV, f"not a compare table of this slameval ({_why(err)})")
            else:
                sequence_pngs = [
                    figure
                    for sub, sub_names in folders
                    if sub.parent == folder and rundir.METRICS_FILE not in sub_names
                    for figure in figures(sub, sub_names)
                ]
                found.comparisons.append(
                    ComparisonResult(
                        folder=relative,
                        cells=cells,
                        rows=rows,
                        method="; ".join(sorted(m for m in methods if m)),
                        figures=sequence_pngs,
                    )
                )
        for name in names:
            if name.endswith(".json") and name not in RESULT_JSON:
                report = _reconstruction_report(folder / name, root)
                if report is not None:
                    found.reconstruction.append(report)
        for name, read in ((srt_sweep.JSON_FILE, _srt_sweep), (dynamism_sweep.JSON_FILE, _dynamism_sweep)):
            if name in names:
                try:
                    content = read(rundir.read_json(folder / name), relative, figures(folder, names))
                except (InputError, KeyError, TypeError, ValidationError) as err:
                    skip(folder / name, f"not a sweep of this slameval ({_why(err)})")
                else:
                    getattr(found, "srt_sweeps" if name == srt_sweep.JSON_FILE else "dynamism_sweeps").append(
                        content
                    )
    found.figures = [
        Figure(path=(folder / name).relative_to(root), png=(folder / name).read_bytes())
        for folder, names in folders
        for name in names
        if name.endswith(".png") and folder / name not in claimed
    ]
    if progress is not None:
        progress(f"reading {root}", len(folders), len(folders))
    return found


def _run_metrics(folder: Path, names: list[str]) -> dict[str, Any]:
    """The metrics.json of the run folder `folder` (holding the files `names`); InputError saying why it is
    not a run's: no config.json beside it, either file not a JSON object, or metrics not RunMetrics'."""
    if rundir.CONFIG_FILE not in names:
        raise InputError(
            f"no {rundir.CONFIG_FILE} beside {rundir.METRICS_FILE}, so not a run folder of slameval"
        )
    for name in (rundir.CONFIG_FILE, rundir.METRICS_FILE):
        try:
            content = rundir.read_json(folder / name)
        except InputError as err:
            raise InputError(f"{name}: {str(err).removeprefix(f'{folder / name}: ')}") from None
        if not isinstance(content, dict):
            raise InputError(f"{name}: not a JSON object")
    try:
        RunMetrics.model_validate(content)
    except ValidationError as err:
        raise InputError(
            f"{rundir.METRICS_FILE}: not the metrics of a run of this slameval ({_why(err)})"
        ) from None
    return content


def _srt_sweep(content: Any, folder: Path, figures: list[Figure]) -> SrtSweepResult:
    return SrtSweepResult(
        folder=folder,
        config=content["config"],
        threshold=content["threshold"],
        levels=content["levels"],
        figures=figures,
    )


def _dynamism_sweep(content: Any, folder: Path, figures: list[Figure]) -> DynamismSweepFiles:
    return DynamismSweepFiles(
        folder=folder,
        config=content["config"],
        levels=content["levels"],
        crossings=content["crossings"],
        figures=figures,
    )


def _reconstruction_report(path: Path, root: Path) -> ReconstructionReport | None:
    """The `dslr eval --json` report in `path` (named relative to `root`), or None when it holds none (other
    JSON files are no error: a folder of results may hold any)."""
    try:
        content = json.loads(path.read_text())
        table = content["table"]
        scores = {method: {k: float(v) for k, v in row.items()} for method, row in table.items()}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if not scores or not all("chamfer_m2" in row for row in scores.values()):
        return None
    extra = {k: v for k, v in content.items() if k != "table"}
    return ReconstructionReport(path=path.relative_to(root), table=scores, extra=extra)
