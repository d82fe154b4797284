"""The one output writer of the studies (compare, the SRT sweep, the dynamism sweep): where a study's folder
is, and its files (texts, CSV tables, JSON documents, figures) written so that an interrupted write never
leaves a result that looks complete."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

from pydantic import BaseModel

from scanio.atomic_files import atomic_file, staged_dir
from scanio.kitti import normalize_sequence_id
from slameval.single_run import rundir
from slameval.single_run.config import RunConfig
from slameval.single_run.naming import study_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass(frozen=True)
class Table:
    """A CSV file: its rows (pydantic models or mappings; None is an empty cell) and its columns, in order."""

    rows: Sequence[BaseModel | Mapping[str, Any]]
    columns: Sequence[str]


# A study file's content: Markdown text, a CSV table, a JSON document, a figure (saved as PNG).
StudyFile = Union[str, Table, dict[str, Any], "Figure"]


def study_folder(run: RunConfig, seq: str, study: str, seeds: Sequence[int] | None) -> Path:
    """OUT/SEQ/STUDY[-BACKEND][-odometry][-firstN][-seeds-K-...] of a study over runs of `run`
    (evaluate.study_name; SEQ normalised)."""
    return rundir.run_dir_path(run.out, normalize_sequence_id(seq), study_name(study, run, seeds))


def study_document(**parts: Any) -> dict[str, Any]:
    """A study's JSON document: `parts` in order, then the versions of the packages that computed it."""
    return {**parts, "versions": rundir.package_versions()}


def _write(path: Path, content: StudyFile) -> None:
    if isinstance(content, str):
        path.write_text(content)
    elif isinstance(content, Table):
        rundir.write_csv(path, content.rows, content.columns)
    elif isinstance(content, dict):
        rundir.write_json(path, content)
    else:
        from slameval.figures.plots import save_figure  # matplotlib is imported where figures are drawn

        save_figure(content, path)


def write_study(folder: Path, files: Mapping[str, StudyFile], together: bool) -> None:
    """Write `files` (file name -> content) into `folder`.

    `together`: the folder is the study's own and appears with all its files in one rename (a rerun replaces
    it whole); else (compare, whose folder holds the runs too) each file is renamed into place on its own."""
    if together:
        with staged_dir(folder) as staging:
            for name, content in files.items():
                _write(staging / name, content)
        return
    for name, content in files.items():
        with atomic_file(Path(folder) / name) as tmp:
            _write(tmp, content)
