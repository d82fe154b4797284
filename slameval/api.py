"""The Python API: what the commands do, callable from a notebook or a script.

Each function takes the same tree its command reads (`slameval config dump run | compare | report`): a config
model, a YAML / JSON file of it (a run's config.json included), or nothing for the defaults, and then keyword
fields of the tree on top, nested as in the YAML (`preprocess={"name": "dslr-seg"}`) or dotted
(`**{"slam.loops.enabled": False}`). Work is reported to an optional `progress` callback
(scanio.progress.Progress; `ProgressBars()` draws bars).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from pydantic import BaseModel

from configtree import TreeSources, build_tree
from scanio.datasets import ScanSequence
from scanio.errors import InputError
from scanio.kitti import KittiSequence
from scanio.progress import Progress
from simtown.catalogue import builtin_config
from slameval.data.location import data_root
from slameval.data.sources import write_simtown
from slameval.grids.compare import CompareConfig, Comparison, run_comparison
from slameval.report import ReportConfig, write_report
from slameval.single_run import rundir
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.single_run.results import RunOutcome

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Tree = TypeVar("Tree", bound=BaseModel)


def _dotted(fields: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted path, value) of each leaf of nested keyword fields."""
    for key, value in fields.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from _dotted(value, f"{path}.")
        else:
            yield path, value.model_dump(mode="json") if isinstance(value, BaseModel) else value


def config_tree(model: type[Tree], config: Tree | str | Path | None = None, **fields: Any) -> Tree:
    """The tree `model` from `config` (an instance, a YAML / JSON file, or None: the defaults) with `fields`
    on top; configtree.ConfigError (one line: where, the field, the problem) for a field that does not fit or
    that is no field of the tree, as `--config` and `--set` refuse them."""
    sources = TreeSources(flags=[(f"{path}={value!r}", path, value) for path, value in _dotted(fields)])
    if isinstance(config, BaseModel):
        sources.document = config.model_dump(mode="json")
    elif config is not None:
        sources.file = Path(config)
    return build_tree(model, sources, recorded_key="config")


def simulate(
    seq: str = "05",
    data: str | Path | None = None,
    frames: int | None = None,
    force: bool = False,
    progress: Progress | None = None,
) -> ScanSequence:
    """Write the built-in SimTown sequence `seq` (an id as `slameval simulate` takes: 05, 05-t3,
    05-platoon, train00 ...; `frames`: only the first N scans) under the data root `data` (None:
    $SLAMEVAL_DATA or the per-user cache) in the KITTI layout, unless it is there already; returns it."""
    root = data_root(None if data is None else Path(data))
    config = builtin_config(seq, frames=frames)
    write_simtown(config, root, force, progress)
    return KittiSequence(root, config.seq)


def run(
    config: RunConfig | str | Path | None = None, progress: Progress | None = None, **fields: Any
) -> RunOutcome:
    """One sequence through one preprocessor and SLAM, scored (as `slameval run`): the run's folder, its
    metrics (RunMetrics: `outcome.metrics.slam.ate_m` in m) and whether a finished run was reused."""
    return evaluate(config_tree(RunConfig, config, **fields), progress)


def compare(
    config: CompareConfig | str | Path | None = None, progress: Progress | None = None, **fields: Any
) -> Comparison:
    """Every sequence (x traffic seed) through every preprocessor (as `slameval compare`): the table's cells
    (mean, sd, paired verdicts), every trial (a failed one with its error), and the Markdown / CSV files and
    figures written; slameval.grids.executors.CellsFailed when every run failed. Its runs go to worker
    processes, which import the calling script: in a script, call it under `if __name__ == "__main__":`."""
    return run_comparison(config_tree(CompareConfig, config, **fields), progress)


def report(
    config: ReportConfig | str | Path | None = None, progress: Progress | None = None, **fields: Any
) -> Path:
    """The HTML page of a folder of results (as `slameval report`: `report(runs_dir="runs", out="pages")`
    writes pages/report.html), written atomically; returns its path. InputError for a missing folder or one
    without results."""
    return write_report(config_tree(ReportConfig, config, **fields), progress)


def run_figure(run: RunOutcome | str | Path, name: str = rundir.PLOT_FILE) -> Figure:
    """A finished run's figure `name` as its run folder holds it (rundir.PLOT_FILE: the aligned trajectory
    coloured by APE, with the loop closures; APE_PLOT_FILE: APE along the drive; SEGMENTS_PLOT_FILE: KITTI's
    segment errors), as a matplotlib Figure; `run` is a RunOutcome or a run folder."""
    from slameval.single_run.run_figures import (
        run_dir_figures,  # matplotlib: imported where figures are drawn
    )

    path = Path(run.path if isinstance(run, RunOutcome) else run)
    figures = run_dir_figures(path)
    if name not in figures:
        raise InputError(f"{path}: no figure {name} (it has {', '.join(figures)})")
    return figures[name]
