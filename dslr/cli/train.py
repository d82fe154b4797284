"""`dslr train STAGE`: train a stage (and the prerequisites a run folder lacks) on SimTown sequences."""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from configtree import FieldFlag, tree_command
from dslr.cli.app import app
from dslr.cli.options import (
    CacheOpt,
    DataDir,
    DslrCommand,
    FramesOpt,
    OptionError,
    StrideOpt,
    cache_folder,
    load_sequences,
)
from dslr.data import DataConfig, TrainingSet, load_labelled_sequence
from dslr.train import STAGES, RunContext, TrainConfig, check_run_dir, run_stage
from scanio.locations import data_root, require_writable_folder
from scanio.progress import ProgressBars

TRAIN_IDS = [f"train{k:02d}" for k in range(6)]
# --STAGE-steps flag name -> StageSteps field.
STEP_FLAG_STAGES = {
    "ae": "ae",
    "disc": "disc",
    "adv": "adv",
    "chcp": "chcp_ae",
    "seg": "seg",
    "dslr-pp": "dslr_pp",
    "uda": "uda",
    "lqi": "lqi",
}

# The flags of TrainConfig's fields; every other field is reached through --config or --set.
TRAIN_FLAGS = (
    FieldFlag("--base-channels", "autoencoder.base_channels"),
    FieldFlag("--batch-size", "batch_size"),
    FieldFlag("--lr", "optimizer.lr"),
    FieldFlag("--finetune-lr", "optimizer.finetune_lr"),
    FieldFlag("--alpha", "alpha"),
    FieldFlag("--mmd-lambda", "mmd_lambda"),
    *(FieldFlag(f"--{stage}-steps", f"steps.{field}") for stage, field in STEP_FLAG_STAGES.items()),
    FieldFlag("--real-data", "seg.real.data"),
    FieldFlag("--real-seq", "seg.real.seq"),
    FieldFlag("--seed", "seed"),
    FieldFlag("--threads", "threads"),
    FieldFlag("--checkpoint-every", "checkpoint_every"),
)


@app.command(cls=DslrCommand)
@tree_command(TrainConfig, TRAIN_FLAGS)
def train(
    config: TrainConfig,
    stage: Annotated[
        str, typer.Argument(help=f"Stage to train: {', '.join(STAGES)}, or all (in that order).")
    ],
    data: DataDir = None,
    seq: Annotated[
        list[str],
        typer.Option(
            "--seq", "-s", help="Training sequences, space-separated (paired dynamic/static scans)."
        ),
    ] = TRAIN_IDS,
    uda_seq: Annotated[
        list[str],
        typer.Option(
            "--uda-seq", help="Target-domain sequences for the uda stage, space-separated (unpaired)."
        ),
    ] = ["uda00", "uda01"],  # noqa: B006 (typer needs a list default; it is not mutated)
    run_dir: Annotated[
        Path, typer.Option("--run-dir", help="Folder for checkpoints, logs and each stage's <stage>.pt.")
    ] = Path("runs/dslr"),
    frames: FramesOpt = None,
    stride: StrideOpt = 1,
    cache: CacheOpt = None,
    progress: Annotated[bool, typer.Option(help="Draw progress bars with the running losses.")] = True,
) -> None:
    """Train STAGE (ae, disc, adv, chcp-ae, seg, dslr++, uda, lqi, or all of them in that order), and any
    prerequisite not yet in RUN_DIR, on SimTown training sequences. A stage whose RUN_DIR/<stage>.pt exists is
    reused; an interrupted stage resumes from its last checkpoint. The training config is a tree
    (dslr.train.TrainConfig): the defaults, then --config FILE (YAML), then the flags, then --set
    PATH=VALUE; the autoencoder's rows and cols come from the data."""
    if stage != "all" and stage not in STAGES:
        raise typer.BadParameter(f"{stage!r}; choose one of {', '.join(STAGES)} or all", param_hint="STAGE")
    require_writable_folder(run_dir, "--run-dir")
    check_run_dir(run_dir)
    real = None
    if stage in ("seg", "all") and config.seg.real.seq:
        if config.seg.real.data is None:
            raise OptionError("--real-seq needs --real-data (seg.real.data): the folder holding them")
        # first: a few real scans, read in seconds, fail before the minutes SimTown's images can take
        real = [load_labelled_sequence(config.seg.real.data, s, DataConfig()) for s in config.seg.real.seq]
    root = data_root(data)
    cache = cache_folder(cache)
    data_config = DataConfig(stride=stride, max_frames=frames)
    train_images = load_sequences(root, list(dict.fromkeys(seq)), data_config, cache)
    target = (
        load_sequences(root, list(dict.fromkeys(uda_seq)), data_config, cache)
        if stage in ("uda", "all")
        else None
    )
    rows, cols = train_images[0].dynamic.shape[2:4]
    config = config.model_copy(
        update={"autoencoder": config.autoencoder.model_copy(update={"rows": rows, "cols": cols})}
    )
    seg_images = None
    if stage in ("seg", "all") and config.unet.rows == "all":
        seg_config = data_config.model_copy(update={"rows": "all"})
        seg_images = load_sequences(root, list(dict.fromkeys(seq)), seg_config, cache)
    training = TrainingSet.from_sequences(train_images, target, seg_images, real)
    Console(stderr=True).print(f"training {stage} on {training.describe()}")
    with ProgressBars() if progress else nullcontext() as bars:
        run_stage(stage, training, config, RunContext(run_dir, bars))
