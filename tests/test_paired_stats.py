"""The paired statistics of repeated trials: spread, bootstrap intervals, Wilcoxon p and the verdict rule."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import wilcoxon

from slameval.grids.paired_stats import (
    BETTER,
    UNDECIDED,
    WORSE,
    bootstrap_indices,
    method_text,
    min_bootstrap_pairs,
    paired_comparison,
    percentile_interval,
    spread,
    verdict,
    wilcoxon_p,
)


def reference_ates(n: int = 8, seed: int = 0) -> np.ndarray:
    """Pure-Dynamic-like ATEs (m) that differ from seed to seed by a factor of two."""
    return np.random.default_rng(seed).uniform(0.05, 0.10, n)


def test_spread_is_the_mean_and_the_sample_sd() -> None:
    s = spread([1.0, 2.0, 4.0])
    assert s.n == 3 and s.mean == pytest.approx(7 / 3)
    assert s.sd == pytest.approx(np.std([1.0, 2.0, 4.0], ddof=1))
    assert spread([0.5]).sd is None
    with pytest.raises(ValueError):
        spread([])


def test_a_clear_halving_over_8_pairs_is_better() -> None:
    reference = reference_ates()
    jitter = np.random.default_rng(1).uniform(0.9, 1.1, reference.size)
    result = paired_comparison(0.5 * reference * jitter, reference)
    assert result.n == 8 and result.verdict == BETTER
    assert result.ratio == pytest.approx(0.5, rel=0.05)
    low, high = result.ratio_ci
    assert low < result.ratio < high < 0.6
    assert result.difference_ci[1] < 0 and result.wilcoxon_p == pytest.approx(2 / 2**8)
    # and the other way round
    assert paired_comparison(reference, 0.5 * reference * jitter).verdict == WORSE


def test_noise_around_one_is_no_decision() -> None:
    reference = reference_ates()
    candidate = reference * np.array([1.08, 0.93, 1.05, 0.96, 1.02, 0.9, 1.1, 0.97])
    result = paired_comparison(candidate, reference)
    low, high = result.ratio_ci
    assert low < 1 < high and result.verdict == UNDECIDED
    assert result.difference_ci[0] < 0 < result.difference_ci[1]
    assert result.wilcoxon_p > 0.2


def test_the_interval_is_repeatable_and_its_rng_seed_matters() -> None:
    reference = reference_ates()
    candidate = reference * np.random.default_rng(2).uniform(0.7, 1.2, reference.size)
    first, again = paired_comparison(candidate, reference), paired_comparison(candidate, reference)
    assert first.ratio_ci == again.ratio_ci
    assert paired_comparison(candidate, reference, seed=1).ratio_ci != first.ratio_ci
    # the percentile interval of the bootstrap means, by hand
    rows = bootstrap_indices(8)
    assert rows.shape == (10_000, 8)
    by_hand = np.exp(percentile_interval(np.log(candidate / reference)[rows].mean(axis=1)))
    assert first.ratio_ci == pytest.approx(by_hand)


def test_wilcoxon_p_is_scipys() -> None:
    reference = reference_ates(7)
    candidate = reference + np.array([0.004, -0.001, 0.006, 0.002, -0.003, 0.005, 0.007])
    assert wilcoxon_p(candidate, reference) == pytest.approx(wilcoxon(candidate, reference).pvalue)
    assert paired_comparison(candidate, reference).wilcoxon_p == pytest.approx(
        wilcoxon(candidate, reference).pvalue
    )
    assert wilcoxon_p(reference, reference) == 1.0  # no difference to rank


def test_five_pairs_all_one_way_report_the_exact_smallest_p() -> None:
    reference = reference_ates(5)
    result = paired_comparison(0.8 * reference, reference)
    # the interval decides; the rank test cannot go below 2 / 2^5 with five pairs, and says so
    assert result.verdict == BETTER and result.wilcoxon_p == pytest.approx(0.0625)
    assert "2 / 2^N" in method_text()


def test_too_few_pairs_never_decide() -> None:
    assert min_bootstrap_pairs(0.95) == 4 and min_bootstrap_pairs(0.99) == 5
    reference = reference_ates(3)
    few = paired_comparison(0.5 * reference, reference)
    assert few.ratio_ci is None and few.verdict == f"{UNDECIDED} (N = 3 < 4 pairs)"
    one = paired_comparison([0.02], [0.04])
    assert one.ratio == pytest.approx(0.5) and one.verdict == f"{UNDECIDED} (1 trial)"


def test_verdict_comes_from_the_interval_only() -> None:
    assert verdict((0.5, 0.999)) == BETTER
    assert verdict((1.001, 2.0)) == WORSE
    assert verdict((0.5, 1.0)) == UNDECIDED and verdict((0.999, 1.001)) == UNDECIDED


def test_bad_samples_are_refused() -> None:
    with pytest.raises(ValueError, match="equal-length"):
        paired_comparison([0.1, 0.2], [0.1])
    with pytest.raises(ValueError, match="positive"):
        paired_comparison([0.1, 0.0], [0.1, 0.1])


def test_paired_rows_script_pairs_two_rows_by_sequence_and_seed(tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    path = tmp_path / "compare-runs.csv"
    lines = ["sequence,traffic_seed,run,label,ate_m"]
    for seed in range(5):
        seq = "05" if seed == 0 else f"05-t{seed}"
        lines += [
            f"{seq},{seed},x-full,A,{0.050 + 0.001 * seed}",
            f"{seq},{seed},x-range,A,{0.040 + 0.001 * seed}",
        ]
    lines.append("05-t5,5,x-full,A,0.09")  # no partner: left out
    path.write_text("\n".join(lines) + "\n")
    script = Path(__file__).resolve().parents[1] / "scripts" / "paired_rows.py"
    out = subprocess.run(
        [sys.executable, str(script), str(path), "--candidate", "A", "--candidate-run", "full",
         "--reference", "A", "--reference-run", "range"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    row = next(line for line in out.splitlines() if line.startswith("| 05 |"))
    assert "| 5 |" in row and row.rstrip().endswith("| worse |")
    assert "+0.0100" in row  # A - B = 0.010 m on every seed
