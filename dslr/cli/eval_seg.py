"""`dslr eval-seg`: the U-Net's point-wise segmentation against the labels of any KITTI-layout sequence."""

from __future__ import annotations

import json
from contextlib import nullcontext
from pathlib import Path

from pydantic import BaseModel, Field
from rich.console import Console
from rich.table import Table

from configtree import FieldFlag, tree_command
from dslr.cli.app import app
from dslr.cli.options import FRAMES_FLAG, SEQ_FLAG, DslrCommand, Frames, Stride, write_text
from dslr.infer import load_model
from dslr.seg_eval import SegScores, SequenceSegScores, pooled, score_sequence
from scanio.kitti import KittiSequence
from scanio.locations import data_root, require_writable_file
from scanio.progress import ProgressBars


class SegEvalConfig(BaseModel):
    """What `dslr eval-seg` scores (the sequences, the weights) and where it writes the scores."""

    data: Path | None = Field(
        None,
        description="KITTI-layout root (sequences/NN/velodyne, labels/ when labelled): a SemanticKITTI "
        "download, ../shared/data/semantickitti-frames, or SimTown. Default: $SLAMEVAL_DATA, else the "
        "per-user cache where `slameval simulate` writes SimTown.",
    )
    seq: list[str] = Field(["00"], description="Sequences, space-separated.")
    weights: Path | None = Field(
        None,
        description="U-Net weights file (the shipped seg.pt, or a run dir's seg.pt). Default: the shipped "
        "one for the sequence's sensor.",
    )
    frames: Frames = None
    stride: Stride = 1
    threshold: float | None = Field(
        None,
        ge=0,
        le=1,
        description="U-Net probability above which a cell is dynamic; null: the U-Net's own.",
    )
    json_report: Path | None = Field(
        None, description="Also write the per-frame and pooled scores as JSON here."
    )
    progress: bool = Field(True, description="Draw a progress bar over the frames.")


# The flags of SegEvalConfig's fields (all of them).
SEG_EVAL_FLAGS = (
    FieldFlag("--data", "data"),
    SEQ_FLAG,
    FieldFlag("--weights", "weights"),
    FRAMES_FLAG,
    FieldFlag("--stride", "stride"),
    FieldFlag("--threshold", "threshold"),
    FieldFlag("--json", "json_report"),
    FieldFlag("--progress/--no-progress", "progress"),
)


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _seg_row(name: str, scores: SegScores) -> list[str]:
    movable = scores.movable_pct
    return [
        name,
        str(scores.points),
        f"{scores.marked_pct:.2f}",
        "-" if movable is None else f"{movable:.2f}",
        _pct(scores.iou),
        _pct(scores.precision),
        _pct(scores.recall),
        "-" if scores.moving is None else f"{_pct(scores.moving_recall)} ({scores.moving})",
    ]


def _print_seg_report(results: list[SequenceSegScores], console: Console) -> None:
    table = Table(title="U-Net segmentation against the labels (movable classes, every point of each scan)")
    for col in ("frame", "points", "marked %", "movable %", "IoU", "precision", "recall", "moving marked"):
        table.add_column(col, justify="right")
    for result in results:
        for frame, scores in zip(result.frames, result.scores, strict=True):
            table.add_row(*_seg_row(f"{result.seq}/{frame:06d}", scores))
        table.add_row(*_seg_row(f"{result.seq} (pooled)", result.total), end_section=True)
    if len(results) > 1:
        table.add_row(*_seg_row("all (pooled)", pooled([s for r in results for s in r.scores])))
    console.print(table)


@app.command(name="eval-seg", cls=DslrCommand)
@tree_command(SegEvalConfig, SEG_EVAL_FLAGS)
def eval_seg_command(config: SegEvalConfig) -> None:
    """The U-Net's point-wise segmentation on any KITTI-layout sequence: per frame and pooled, the IoU,
    precision and recall of the movable classes (what it is trained to mark), the share of the moving
    classes' points it marks, and the share of all points it marks (alone, for unlabelled scans)."""
    if config.json_report is not None:
        require_writable_file(config.json_report, "--json")
    root = data_root(config.data)
    sequences = [KittiSequence(root, s) for s in dict.fromkeys(config.seq)]
    picked = [list(range(0, len(s), config.stride))[: config.frames] for s in sequences]
    results, total, done = [], sum(map(len, picked)), 0
    with ProgressBars() if config.progress else nullcontext() as bars:

        def frame_done() -> None:
            nonlocal done
            done += 1
            if bars is not None:
                bars("segmenting", done, total)

        for sequence, indices in zip(sequences, picked, strict=True):
            results.append(score_sequence(sequence, indices, config.weights, config.threshold, frame_done))
    _print_seg_report(results, Console())
    if config.json_report is not None:
        report = {
            "weights": str(config.weights or "shipped"),
            "threshold": config.threshold
            or load_model("seg", config.weights, sequences[0].sensor_preset).config.threshold,
            "sequences": {
                r.seq: {
                    "frames": {f"{i:06d}": s.summary() for i, s in zip(r.frames, r.scores, strict=True)},
                    "pooled": r.total.summary(),
                }
                for r in results
            },
            "pooled": pooled([s for r in results for s in r.scores]).summary(),
        }
        write_text(config.json_report, json.dumps(report, indent=2) + "\n")
