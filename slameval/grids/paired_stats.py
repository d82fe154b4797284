"""Statistics of repeated trials: mean and spread, and a paired comparison of a method against a reference.

Pure functions on arrays (no I/O), shared by `compare` and the sweeps. A trial is one run on one traffic
seed; a candidate and the reference are paired when they ran on the same seed (the same traffic).

The paired comparison of candidate ATEs c_i against reference ATEs r_i (metres, i = 1..N):

- ratio: the geometric mean of the per-seed ratios c_i / r_i (below 1: the candidate's error is smaller);
- difference: the mean of c_i - r_i (metres);
- their 95% confidence intervals: percentile bootstrap over the seeds (the pairs are resampled with
  replacement, RESAMPLES times, from a NumPy generator seeded with RNG_SEED, so an interval is repeatable);
- p: the two-sided Wilcoxon signed-rank test on the differences (scipy.stats.wilcoxon with its defaults:
  the exact null distribution for N <= 50 without ties or zero differences). With N pairs the smallest
  possible p is 2 / 2^N: 0.0625 at N = 5, below 0.05 only from N = 6;
- verdict: "better" when the whole ratio interval lies below 1, "worse" when it lies above 1, else
  "no decision". With fewer than `min_bootstrap_pairs()` pairs (4 at 95%) the bootstrap interval is little
  more than the range of the data, and the verdict is "no decision" whatever the ratios.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel, Field

LEVEL = 0.95
RESAMPLES = 10_000
RNG_SEED = 0

BETTER, WORSE, UNDECIDED = "better", "worse", "no decision"


class Spread(BaseModel):
    """Mean and sample standard deviation of N trials (same unit as the values)."""

    n: int = Field(description="number of trials")
    mean: float
    sd: float | None = Field(description="sample standard deviation (ddof 1); None for one trial")


def spread(values: Sequence[float] | np.ndarray) -> Spread:
    """Mean and sample sd of `values` (at least one)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        raise ValueError("no values to summarise")
    return Spread(n=int(x.size), mean=float(x.mean()), sd=float(x.std(ddof=1)) if x.size > 1 else None)


def min_bootstrap_pairs(level: float = LEVEL) -> int:
    """The fewest pairs whose percentile bootstrap can cut a (1 - level) / 2 tail finer than the resamples
    made of one pair N times: each of those has probability N^-N, together N^(1 - N) (N = 2: 0.5,
    3: 0.11, 4: 0.016), which must stay below (1 - level) / 2. Below this N the interval's ends are data
    points, not estimates; 4 at 95%."""
    n = 2
    while float(n) ** (1 - n) >= (1.0 - level) / 2.0:
        n += 1
    return n


def bootstrap_indices(n: int, resamples: int = RESAMPLES, seed: int = RNG_SEED) -> np.ndarray:
    """(resamples, n) int array: each row a resample with replacement of the indices 0..n-1, seeded."""
    return np.random.default_rng(seed).integers(0, n, size=(resamples, n))


def percentile_interval(estimates: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """The central `level` interval of bootstrap estimates (percentile method)."""
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.percentile(estimates, [tail, 100.0 - tail])
    return float(low), float(high)


def wilcoxon_p(candidate: Sequence[float] | np.ndarray, reference: Sequence[float] | np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p of the paired differences candidate - reference (scipy's defaults);
    1.0 when every difference is zero (nothing to rank)."""
    c, r = np.asarray(candidate, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    if np.all(c == r):
        return 1.0
    from scipy.stats import wilcoxon  # half a second to import: only where a p is computed

    return float(wilcoxon(c, r).pvalue)


def verdict(ratio_interval: tuple[float, float]) -> str:
    """better / worse when the ratio interval lies wholly below / above 1, else no decision."""
    low, high = ratio_interval
    if high < 1.0:
        return BETTER
    if low > 1.0:
        return WORSE
    return UNDECIDED


class PairedComparison(BaseModel):
    """A candidate against the reference over N paired trials (see the module docstring for the method)."""

    n: int = Field(description="number of pairs")
    ratio: float = Field(description="geometric mean of candidate / reference")
    ratio_ci: tuple[float, float] | None = Field(description="bootstrap interval of the ratio; None: too few")
    difference: float = Field(description="mean of candidate - reference (the values' unit)")
    difference_ci: tuple[float, float] | None = Field(description="bootstrap interval of the difference")
    wilcoxon_p: float = Field(description="two-sided Wilcoxon signed-rank p of the differences")
    verdict: str = Field(description="better, worse, or 'no decision' with the reason when N is too small")


def paired_comparison(
    candidate: Sequence[float] | np.ndarray,
    reference: Sequence[float] | np.ndarray,
    level: float = LEVEL,
    resamples: int = RESAMPLES,
    seed: int = RNG_SEED,
) -> PairedComparison:
    """Compare paired positive values (candidate[i] and reference[i] from the same trial), e.g. ATEs in m.

    ValueError for unequal lengths, no pairs, or a value that is not positive (no ratio)."""
    c, r = np.asarray(candidate, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    if c.shape != r.shape or c.ndim != 1 or c.size == 0:
        raise ValueError(f"paired comparison needs two equal-length 1-d samples, got {c.shape} and {r.shape}")
    if not (np.all(c > 0) and np.all(r > 0)):
        raise ValueError("paired ratios need positive values")
    n = int(c.size)
    log_ratio, difference = np.log(c / r), c - r
    ratio_ci = difference_ci = None
    if n >= min_bootstrap_pairs(level):
        rows = bootstrap_indices(n, resamples, seed)
        ratio_ci = tuple(np.exp(percentile_interval(log_ratio[rows].mean(axis=1), level)))
        difference_ci = percentile_interval(difference[rows].mean(axis=1), level)
    if n == 1:
        decided = f"{UNDECIDED} (1 trial)"
    elif ratio_ci is None:
        decided = f"{UNDECIDED} (N = {n} < {min_bootstrap_pairs(level)} pairs)"
    else:
        decided = verdict(ratio_ci)
    return PairedComparison(
        n=n,
        ratio=float(np.exp(log_ratio.mean())),
        ratio_ci=ratio_ci,
        difference=float(difference.mean()),
        difference_ci=difference_ci,
        wilcoxon_p=wilcoxon_p(c, r),
        verdict=decided,
    )


def method_text(level: float = LEVEL, resamples: int = RESAMPLES, seed: int = RNG_SEED) -> str:
    """The comparison method and the verdict rule in one sentence, for table notes and CSV files."""
    return (
        f"paired per traffic seed against the reference; ratio = geometric mean of the per-seed ATE ratios, "
        f"difference = mean of the per-seed ATE differences (m); {100 * level:g}% percentile bootstrap over "
        f"the seeds ({resamples} resamples, RNG seed {seed}); p = two-sided Wilcoxon signed-rank on the "
        f"differences (scipy, exact for N <= 50; smallest possible p = 2 / 2^N); verdict: better if the "
        f"whole ratio interval is below 1, worse if above 1, else no decision (always with fewer than "
        f"{min_bootstrap_pairs(level)} pairs)"
    )
