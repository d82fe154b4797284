"""slameval: does removing dynamic objects from LiDAR scans make SLAM better, and by how much?

The Python API (slameval.api), the same trees the commands read:

    import slameval
    slameval.simulate("05", data="simtown", frames=40)
    outcome = slameval.run(seq="05", data="simtown", preprocess={"name": "detect-delete"})
    print(outcome.metrics.slam.ate_m)
"""

from slameval.api import compare, config_tree, report, run, run_figure, simulate
from slameval.grids.compare import CompareConfig, Comparison
from slameval.preprocess import PreprocessConfig, Preprocessor
from slameval.single_run.config import RunConfig
from slameval.single_run.results import RunMetrics, RunOutcome
from slameval.version import __version__

__all__ = [
    "__version__",
    "CompareConfig",
    "Comparison",
    "PreprocessConfig",
    "Preprocessor",
    "RunConfig",
    "RunMetrics",
    "RunOutcome",
    "compare",
    "config_tree",
    "report",
    "run",
    "run_figure",
    "simulate",
    "__version__",
]
