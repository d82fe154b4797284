"""Leave-one-sequence-out selection of the U-Net's recipe, steps and threshold on real labelled scans.

For each recipe and each of the real training sequences (semantickitti-mini: 01, 02, 03, 05, 06, 07, 09,
10), the seg stage trains on SimTown's training sequences and the other real training sequences, and the
U-Net is scored on the left-out sequence's scans at each of --eval-steps and each of --thresholds (pooled
movable IoU, precision, recall and the share marked against the labels', over all left-out scans). The
measure-only sequences (00, 08) and semantickitti-frames are never read. Each fold's U-Net at each step is
kept (OUT/<recipe>/<fold>/seg-<steps>.pt): a rerun trains only what is missing. Writes OUT/loso.csv (one
row per recipe, steps, threshold and fold) and OUT/loso.md (the pooled table), atomically.

    .venv/bin/python scripts/select_seg.py --init runs/seg-weights/simtown/seg.pt [--out runs/seg-select]
        [--recipes finetune-mixed finetune-real scratch-mixed] [--eval-steps 100 200 400] [--seed 0]

`--init` is the SimTown-trained U-Net the fine-tuning recipes start from (scripts/train_seg.sh trains it
first: the seg stage on SimTown alone). Runs on one torch thread.
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path

from dslr.data import DataConfig, TrainingSet, load_labelled_sequence, load_sequence
from dslr.seg_eval import SegScores, pooled, score_sequence
from dslr.train import RunContext, TrainConfig, run_stage
from scanio.atomic_files import atomic_file
from scanio.kitti import KittiSequence
from slameval.data.location import data_root

REAL_TRAIN = ("01", "02", "03", "05", "06", "07", "09", "10")
SIMTOWN_TRAIN = ("train00", "train01", "train02", "train03", "train04", "train05")
# what every recipe shares: the augmentations a small real set needs on top of the seg stage's defaults
AUGMENT = {"mirror": True, "rotate": True, "beam_dropout": 0.05}
RECIPES: dict[str, dict] = {
    # SimTown pre-training (--init), then fine-tuning on batches half real, half SimTown
    "finetune-mixed": {"init": True, "real": {"fraction": 0.5}},
    # the same on real batches only
    "finetune-real": {"init": True, "real": {"fraction": 1.0}},
    # a fresh U-Net on batches half real, half SimTown
    "scratch-mixed": {"init": False, "real": {"fraction": 0.5}},
}
COUNTS = ("points", "marked", "movable", "true_positive", "moving", "moving_marked")
FIELDS = ("recipe", "steps", "threshold", "fold", *COUNTS)


def recipe_config(name: str, init: Path, real_root: Path, folds: list[str], seed: int) -> TrainConfig:
    """The seg stage's config of a recipe trained on the real sequences `folds`."""
    recipe = RECIPES[name]
    seg = {
        "augment": AUGMENT,
        "real": {**recipe["real"], "data": real_root, "seq": folds},
        "init": init if recipe["init"] else None,
    }
    return TrainConfig.model_validate({"seg": seg, "seed": seed, "threads": 1})


def train_fold(data: TrainingSet, config: TrainConfig, fold_dir: Path, steps: list[int]) -> dict[int, Path]:
    """The U-Net after each of `steps` (ascending), each kept as fold_dir/seg-<steps>.pt; training resumes
    from the stage's checkpoint, so the weights at 200 steps are those of one 200-step run."""
    kept = {}
    for n in steps:
        path = fold_dir / f"seg-{n:05d}.pt"
        if not path.exists():
            staged = config.model_copy(update={"steps": config.steps.model_copy(update={"seg": n})})
            run_stage("seg", data, staged, RunContext(fold_dir))
            shutil.move(fold_dir / "seg.pt", path)
        kept[n] = path
    return kept


def score_rows(
    recipe: str, fold: str, real_root: Path, kept: dict[int, Path], thresholds: list[float]
) -> list[list]:
    """One row (FIELDS) per steps and threshold: the U-Net's pooled counts on the fold's scans."""
    sequence = KittiSequence(real_root, fold)
    rows = []
    for steps, weights in kept.items():
        for t in thresholds:
            s = score_sequence(sequence, list(range(len(sequence))), weights, t).total
            rows.append([recipe, steps, t, fold, *(getattr(s, k) for k in COUNTS)])
    return rows


def pooled_table(rows: list[list]) -> list[str]:
    """Markdown rows: each recipe, steps and threshold pooled over its folds."""
    groups: dict[tuple, list[SegScores]] = {}
    for recipe, steps, t, _fold, *counts in rows:
        scores = SegScores(**dict(zip(COUNTS, counts, strict=True)))
        groups.setdefault((recipe, steps, t), []).append(scores)
    lines = [
        "| recipe | steps | threshold | folds | IoU | precision | recall | marked % | labels % |",
        "|:---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    best = max(groups, key=lambda k: pooled(groups[k]).iou or 0.0)
    for key, frames in groups.items():
        s = pooled(frames)
        mark = " **(best)**" if key == best else ""
        lines.append(
            f"| {key[0]}{mark} | {key[1]} | {key[2]} | {len(frames)} | {s.iou:.3f} | {s.precision:.3f} | "
            f"{s.recall:.3f} | {s.marked_pct:.2f} | {s.movable_pct:.2f} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real-data", type=Path, default=Path("../shared/data/semantickitti-mini"))
    parser.add_argument("--simtown-data", type=Path, default=None, help="SimTown root (default: data root)")
    parser.add_argument("--init", type=Path, required=True, help="SimTown-trained seg.pt to fine-tune")
    parser.add_argument("--out", type=Path, default=Path("runs/seg-select"))
    parser.add_argument("--recipes", nargs="+", default=list(RECIPES), choices=list(RECIPES))
    parser.add_argument("--folds", nargs="+", default=list(REAL_TRAIN), choices=list(REAL_TRAIN))
    parser.add_argument("--eval-steps", nargs="+", type=int, default=[100, 200, 400])
    parser.add_argument("--thresholds", nargs="+", type=float, default=[0.3, 0.4, 0.5, 0.6])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    simtown = args.simtown_data or data_root()
    window = [load_sequence(simtown, s, DataConfig(stride=2)) for s in SIMTOWN_TRAIN]
    every_beam = [load_sequence(simtown, s, DataConfig(stride=2, rows="all")) for s in SIMTOWN_TRAIN]
    real = {s: load_labelled_sequence(args.real_data, s, DataConfig()) for s in REAL_TRAIN}
    rows: list[list] = []
    for recipe in args.recipes:
        for fold in args.folds:
            others = [s for s in REAL_TRAIN if s != fold]
            data = TrainingSet.from_sequences(window, None, every_beam, [real[s] for s in others])
            config = recipe_config(recipe, args.init, args.real_data, others, args.seed)
            kept = train_fold(data, config, args.out / recipe / fold, sorted(args.eval_steps))
            rows += score_rows(recipe, fold, args.real_data, kept, args.thresholds)
            print(f"{recipe} without {fold}: done", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_file(args.out / "loso.csv") as tmp, open(tmp, "w", newline="") as f:
        csv.writer(f).writerows([FIELDS, *rows])
    table = "\n".join(pooled_table(rows)) + "\n"
    with atomic_file(args.out / "loso.md") as tmp:
        Path(tmp).write_text(table)
    print(table)


if __name__ == "__main__":
    main()
