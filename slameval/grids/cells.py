"""The cell: one sequence through one preprocessor over its trials (mean and sd of each score, the
comparison with the reference), the schema of compare.csv and dynamism.csv and its CSV row both ways."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, Field

from slameval.grids.paired_stats import PairedComparison, Spread
from slameval.preprocess import PreprocessConfig, preprocessor_label

REFERENCE = "pure-dynamic"  # every preprocessor is compared with this one
REFERENCE_VERDICT = "reference"
# Averaged over a cell's trials (mean and sd), in table order, with their Markdown headers and digits.
AVERAGED = {
    "ate_m": ("ATE (m)", 3),
    "odometry_ate_m": ("ATE odom. (m)", 3),
    "drift_m": ("drift (m)", 3),
    "rpe_trans_m": ("RPE trans (m)", 4),
    "rpe_rot_deg": ("RPE rot (deg)", 4),
    "loop_closures": ("closures", 1),
    "chamfer_m2": ("CD to static (m²)", 3),
    "sa_pct": ("SA%", 1),
    "da_pct": ("DA%", 1),
    "aa_pct": ("AA%", 1),
    "segmentation_iou": ("seg. IoU", 3),
    "static_pct": ("S%", 1),
    "stationary_dynamic_pct": ("SD%", 1),
    "moving_dynamic_pct": ("MD%", 1),
}
REFERENCE_LABEL = preprocessor_label(PreprocessConfig(name=REFERENCE))
COMPARISON_COLUMNS = (
    "ate_ratio",
    "ate_ratio_ci_low",
    "ate_ratio_ci_high",
    "ate_diff_m",
    "ate_diff_ci_low_m",
    "ate_diff_ci_high_m",
    "wilcoxon_p",
)
# Columns of compare.csv files written before their rename, by their present name.
RENAMED_COLUMNS = {"preprocessor": "run"}
CELL_COLUMNS = (
    "sequence",
    "backend",
    "run",
    "label",
    "n",
    "traffic_seeds",
    "frames",
    *(c for field in AVERAGED for c in (field, f"{field}_sd")),
    "wrong_closures",
    *COMPARISON_COLUMNS,
    "verdict",
    "method",
)


class CompareCell(BaseModel):
    """One cell of the table: one sequence through one preprocessor over its trials."""

    sequence: str = Field(description="the sequence as asked for (the traffic variants' seed-0 id)")
    backend: str = Field("kiss-icp", description="the odometry backend")
    run: str = Field(description="run name: preprocessor and options")
    label: str = Field(description="the preprocessor as the paper names it: 'DSLR-Seg (GT-Seg)'")
    traffic_seeds: list[int] | None = Field(description="the trials' traffic seeds; None: one run, no seeds")
    frames: int | None
    values: dict[str, Spread | None] = Field(description="AVERAGED field -> spread over trials (None: none)")
    wrong_closures: int | None = Field(description="wrong closures summed over the trials")
    versus_reference: PairedComparison | None = Field(
        description=f"ATE against {REFERENCE} on the same seeds; None for the reference and without scores"
    )
    verdict: str

    @property
    def n(self) -> int:
        """The number of trials."""
        return 1 if self.traffic_seeds is None else len(self.traffic_seeds)

    def csv_row(self, method: str) -> dict[str, Any]:
        """The cell as a flat CSV row (CELL_COLUMNS)."""
        row: dict[str, Any] = {
            "sequence": self.sequence,
            "backend": self.backend,
            "run": self.run,
            "label": self.label,
            "n": self.n,
            "traffic_seeds": None if self.traffic_seeds is None else " ".join(map(str, self.traffic_seeds)),
            "frames": self.frames,
            "wrong_closures": self.wrong_closures,
            "verdict": self.verdict,
            "method": method,
        }
        for field, value in self.values.items():
            row[field] = None if value is None else value.mean
            row[f"{field}_sd"] = None if value is None else value.sd
        paired = self.versus_reference
        ratio_ci = (None, None) if paired is None or paired.ratio_ci is None else paired.ratio_ci
        diff_ci = (None, None) if paired is None or paired.difference_ci is None else paired.difference_ci
        comparison = (
            None if paired is None else paired.ratio,
            *ratio_ci,
            None if paired is None else paired.difference,
            *diff_ci,
            None if paired is None else paired.wilcoxon_p,
        )
        return row | dict(zip(COMPARISON_COLUMNS, comparison, strict=True))

    @classmethod
    def from_csv_row(cls, row: Mapping[str, str]) -> CompareCell:
        """The cell a compare.csv row (csv_row's, as csv.DictReader reads it) holds; an AVERAGED field
        missing from an older file is None. KeyError / ValueError for a row that is not one."""
        row = {RENAMED_COLUMNS.get(column, column): value for column, value in row.items()}

        def number(column: str) -> float | None:
            return float(row[column]) if row.get(column) else None

        def interval(low: str, high: str) -> tuple[float, float] | None:
            bounds = number(low), number(high)
            return None if None in bounds else bounds  # type: ignore[return-value]

        n = int(row["n"])
        values = {}
        for field in AVERAGED:
            mean = number(field)
            values[field] = None if mean is None else Spread(n=n, mean=mean, sd=number(f"{field}_sd"))
        ratio, difference, p = number("ate_ratio"), number("ate_diff_m"), number("wilcoxon_p")
        paired = None
        if ratio is not None and difference is not None and p is not None:
            paired = PairedComparison(
                n=n,
                ratio=ratio,
                ratio_ci=interval("ate_ratio_ci_low", "ate_ratio_ci_high"),
                difference=difference,
                difference_ci=interval("ate_diff_ci_low_m", "ate_diff_ci_high_m"),
                wilcoxon_p=p,
                verdict=row["verdict"],
            )
        seeds = [int(k) for k in row["traffic_seeds"].split()] if row.get("traffic_seeds") else None
        return cls(
            sequence=row["sequence"],
            backend=row.get("backend") or "kiss-icp",
            run=row["run"],
            label=row["label"],
            traffic_seeds=seeds,
            frames=int(row["frames"]) if row.get("frames") else None,
            values=values,
            wrong_closures=int(row["wrong_closures"]) if row.get("wrong_closures") else None,
            versus_reference=paired,
            verdict=row["verdict"],
        )
