"""The studies' one output writer: where a study's folder is, its files as the readers read them, and no
complete-looking result after a failed write."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from slameval.grids.study_output import Table, study_document, study_folder, write_study
from slameval.single_run.config import RunConfig
from slameval.slam import LoopClosureConfig, SlamConfig


def test_study_folder_names_the_sequence_and_the_runs_settings(tmp_path: Path) -> None:
    run = RunConfig(seq="5", out=tmp_path, frames=10, slam=SlamConfig(loops=LoopClosureConfig(enabled=False)))
    assert (
        study_folder(run, run.seq, "sweep-noise", [0, 1])
        == tmp_path / "05" / "sweep-noise-odometry-first10-seeds-0-1"
    )
    assert study_folder(run.model_copy(update={"frames": None}), "05", "dynamism", None) == (
        tmp_path / "05" / "dynamism-odometry"
    )


def test_write_study_writes_tables_documents_and_texts(tmp_path: Path) -> None:
    folder = tmp_path / "05" / "study"
    files = {
        "study.md": "| a |\n",
        "study.csv": Table(
            [{"level": 0.5, "ate_m": None}, {"level": 1.0, "ate_m": 0.25}], ["level", "ate_m"]
        ),
        "study.json": study_document(config={"k": 2.0}, levels=[1, 2]),
    }
    write_study(folder, files, together=True)
    assert sorted(p.name for p in tmp_path.joinpath("05").iterdir()) == ["study"]
    assert (folder / "study.md").read_text() == "| a |\n"
    with open(folder / "study.csv", newline="") as f:
        assert list(csv.DictReader(f)) == [{"level": "0.5", "ate_m": ""}, {"level": "1.0", "ate_m": "0.25"}]
    document = json.loads((folder / "study.json").read_text())
    assert list(document) == ["config", "levels", "versions"] and document["levels"] == [1, 2]
    assert "numpy" in document["versions"]


def test_a_failed_write_leaves_the_old_study_or_none(tmp_path: Path) -> None:
    folder = tmp_path / "study"
    broken = {"a.md": "new\n", "b.csv": Table([{"x": 1}], ["x", "missing column"])}
    with pytest.raises(KeyError):
        write_study(folder, broken, together=True)
    assert not tmp_path.joinpath("study").exists() and list(tmp_path.iterdir()) == []
    write_study(folder, {"a.md": "old\n"}, together=True)
    with pytest.raises(KeyError):
        write_study(folder, broken, together=True)
    assert [p.name for p in folder.iterdir()] == ["a.md"] and (folder / "a.md").read_text() == "old\n"


def test_files_written_one_by_one_are_each_whole(tmp_path: Path) -> None:
    (tmp_path / "runs").mkdir()  # a compare folder holds the runs too: they stay
    (tmp_path / "compare.md").write_text("old\n")
    broken = {"compare.md": "new\n", "compare.csv": Table([{"x": 1}], ["missing column"])}
    with pytest.raises(KeyError):
        write_study(tmp_path, broken, together=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare.md", "runs"]  # no half-written CSV
    assert (tmp_path / "compare.md").read_text() == "new\n"
