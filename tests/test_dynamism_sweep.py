"""`slameval dynamism-sweep`: densities, the 2x crossing per preprocessor, and a small run end to end."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib.image
import pytest

from scanio.errors import InputError
from simtown.catalogue import builtin_config
from simtown.generator import generate_sequence
from slameval.grids.dynamism_sweep import (
    CSV_FILE,
    TRIALS_FILE,
    DensityLevel,
    crossing,
    crossing_text,
    density_sequence,
    sweep_densities,
)
from slameval.grids.rows import CompareRow
from slameval.grids.summary import summarise


def test_densities_start_at_none_and_grow() -> None:
    assert sweep_densities(["jam", "light", "4.2"]) == ["none", "light", "4.2", "jam"]
    assert sweep_densities(["none", "dense", "7.5"]) == ["none", "dense"]  # 7.5 is dense
    with pytest.raises(InputError, match="not a density"):
        sweep_densities(["rush-hour"])
    assert density_sequence("05", "dense") == "05-dense"
    assert density_sequence("05-platoon-jam-t2", "none") == "05-platoon-none"
    assert density_sequence("5", None) == "05"


def _level(density: str, md: float, ates: dict[str, float]) -> DensityLevel:
    rows = {
        name: CompareRow(
            sequence=f"05-{density}",
            traffic_seed=0,
            run=name,
            label=name.upper(),
            frames=10,
            ate_m=ate,
            odometry_ate_m=ate,
            drift_m=ate,
            rpe_trans_m=0.01,
            rpe_rot_deg=0.1,
            loop_closures=0,
            wrong_closures=0,
            chamfer_m2=None,
            static_pct=90.0 - md,
            stationary_dynamic_pct=10.0,
            moving_dynamic_pct=md,
        )  # fmt: skip
        for name, ate in ates.items()
    }
    reference = [rows["pd"]]
    cells = [
        summarise(f"05-{density}", [0], [row], None if name == "pd" else reference)
        for name, row in rows.items()
    ]
    return DensityLevel(
        density=density, movers_per_100m=0.0, sequence=f"05-{density}", cells=cells, rows=list(rows.values())
    )


def test_the_crossing_is_where_the_mean_ate_first_exceeds_k_times_its_value_without_traffic() -> None:
    levels = [
        _level("none", 0.0, {"pd": 0.05, "dd": 0.04}),
        _level("normal", 4.0, {"pd": 0.08, "dd": 0.05}),
        _level("jam", 12.0, {"pd": 0.14, "dd": 0.06}),
    ]
    pd, dd = crossing(levels, 0, 2.0), crossing(levels, 1, 2.0)
    # pd passes 0.10 between MD 4 (0.08) and 12 (0.14): at 4 + 8 * 0.02 / 0.06
    assert pd.md_pct == pytest.approx(4 + 8 / 3) and pd.between == ("normal", "jam")
    assert pd.max_ratio == pytest.approx(2.8) and "MD 6.7%, between normal and jam" in crossing_text(pd, 2.0)
    assert dd.md_pct is None and dd.between is None and dd.max_ratio == pytest.approx(1.5)
    assert "never above 2 x" in crossing_text(dd, 2.0)


@pytest.fixture(scope="module")
def density_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """SimTown 05 with no moving traffic and in a jam (traffic seeds 0 and 1; at none every seed gives
    05-none), 8 frames each."""
    root = tmp_path_factory.mktemp("densities")
    for seq in ("05-none", "05-jam", "05-jam-t1"):
        generate_sequence(builtin_config(seq, frames=8), root)
    return root


def test_dynamism_sweep_end_to_end(density_root, tmp_path, cli) -> None:
    args = ["dynamism-sweep", "--seq", "05", "--traffic", "jam", "--seeds", "2", "--preproc", "pure-dynamic"]
    args += ["--data", str(density_root), "--out", str(tmp_path), "--no-loop-closure"]
    code, out, err = cli(*args)
    assert code == 0, err
    folder = tmp_path / "05" / "dynamism-odometry-seeds-0-1"
    assert "| Pure-Dynamic |" in out and "N = 2 traffic seeds (0 1) per density" in out
    with open(folder / CSV_FILE, newline="") as f:
        cells = list(csv.DictReader(f))
    # at none both seeds give the same scans: one trial, not two copies of it
    assert [(c["density"], c["n"], c["traffic_seeds"], c["verdict"]) for c in cells] == [
        ("none", "1", "0", "reference"),
        ("jam", "2", "0 1", "reference"),
    ]
    md = [float(c["moving_dynamic_pct"]) for c in cells]
    assert md[0] == 0.0 and md[1] > 1.0  # nothing moves at none; a jam does
    with open(folder / TRIALS_FILE, newline="") as f:
        assert sorted(r["sequence"] for r in csv.DictReader(f)) == [
            "05-jam",
            "05-jam-t1",
            "05-none",
        ]
    assert matplotlib.image.imread(folder / "dynamism.png").shape[2] in (3, 4)
