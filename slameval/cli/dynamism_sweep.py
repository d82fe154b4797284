"""`slameval dynamism-sweep`: SLAM error against the share of moving points, one curve per preprocessor."""

from __future__ import annotations

from rich.console import Console

from configtree import FieldFlag, prefixed, tree_command
from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import EXECUTOR_FLAGS, RUN_FLAGS, SEED_FLAGS, SlamevalCommand
from slameval.grids.dynamism_sweep import DynamismSweepConfig, markdown_report, run_dynamism_sweep

DYNAMISM_FLAGS = (
    FieldFlag("--seq", "run.seq", aliases=("-s",)),
    FieldFlag("--traffic", "densities"),
    FieldFlag("--preproc", "preprocessors", aliases=("-p",)),
    FieldFlag("--seg", "segs"),
    FieldFlag("--backend", "run.slam.odometry.backend"),
    *SEED_FLAGS,
    FieldFlag("--k", "k"),
    *EXECUTOR_FLAGS,
    *prefixed("run", RUN_FLAGS),
)


@app.command("dynamism-sweep", cls=SlamevalCommand)
@tree_command(DynamismSweepConfig, DYNAMISM_FLAGS)
def dynamism_sweep(config: DynamismSweepConfig) -> None:
    """The same drive at increasing moving-traffic density, every preprocessor, several traffic seeds: SLAM
    ATE against the moving-point share MD%, and where each preprocessor's ATE first doubles.

    The sweep is the config tree (`slameval config dump dynamism-sweep`): the defaults, then --config FILE,
    then the flags, then --set. Each density D and traffic seed K is the SimTown sequence <seq>-<D>[-t<K>]
    (generated on first use without --data); every preprocessor (and pure-dynamic, the reference) runs on
    each, reusing finished runs. Per density: MD% (the percent of a scan's points on moving objects, mean
    over the seeds), each preprocessor's mean ATE ± sample sd over the seeds and its paired verdict against
    pure-dynamic (see `compare`). Per preprocessor: the MD% at which its mean ATE first exceeds K x its ATE
    with no moving traffic (linearly interpolated between densities), or that it never does. Writes
    OUT/SEQ/dynamism[-odometry][-firstN]-seeds-K-.../ (dynamism.md, dynamism.csv, dynamism-trials.csv,
    dynamism.json, dynamism.png: one curve per preprocessor, error bars ± sd, dashed lines at K x each
    curve's first value) atomically. The runs go to --executor: local (--jobs processes) or ray
    (--address); when one fails the others finish, no sweep folder is written and the command exits 1. Bad
    input exits 2.
    """
    stderr = Console(stderr=True)
    with ProgressBars(stderr) as progress:
        result = run_dynamism_sweep(config, progress)
    print(markdown_report(result), end="")
    stderr.print(f"sweep: {result.folder} ({result.markdown.name}, {result.figure.name}, CSV, JSON)")
