"""The base of every preprocessor: a `name`, `settings()`, `revision()` and `__call__(scan) -> scan`."""

from __future__ import annotations

from typing import Any, ClassVar

from scanio.scan import Scan
from slameval.preprocess.config import PreprocessConfig

# A network pass per scan against a Pure-Dynamic run's time per frame, one rough figure for every network
# (docs/results/revisions.md: the runs it comes from). Only the order of a grid's runs uses it.
NETWORK_PASS_COST = 0.5


class Preprocessor:
    """Base of all preprocessors: `name`, `needs_labels`, `settings()` and `__call__(scan) -> scan`."""

    name: ClassVar[str]
    title: ClassVar[str] = ""  # as the paper names it, for tables and figures ("": the name)
    needs_labels: ClassVar[bool] = False
    # A corruption degrades scans on purpose (the sweeps); `preprocessor_names()` and `all` leave it out.
    corruption: ClassVar[bool] = False

    def __init__(self, config: PreprocessConfig) -> None:
        self.config = config

    def settings(self) -> dict[str, Any]:
        """The options this preprocessor's output depends on (recorded with every run)."""
        return {"name": self.name}

    def revision(self) -> int:
        """The revision of the code behind this preprocessor's output with these settings (recorded with every
        run): a fix that changes the output raises it, so that runs made before the fix are recomputed, not
        reused. A subclass that uses the dslr networks returns `network_revision()`."""
        return 1

    @classmethod
    def relative_cost(cls, config: PreprocessConfig) -> float:
        """A run's expected time per frame with `config` against Pure-Dynamic's (1.0): a grid starts its
        longest runs first (slameval.grids.executors). Each network pass per scan adds NETWORK_PASS_COST."""
        return 1.0

    @property
    def sensor(self) -> str:
        """The LiDAR preset the range-image models assume."""
        return self.config.sensor or "hdl64"

    def __call__(self, scan: Scan) -> Scan:
        raise NotImplementedError
