"""The `dslr` command line: train the models (`dslr train STAGE`), the reconstruction table (`dslr eval`), and
copying a run's weights into the package with model cards (`dslr export`)."""

from __future__ import annotations

import json
import logging
import os
import shutil
import sys
from contextlib import nullcontext
from pathlib import Path
from typing import Annotated

import platformdirs
import typer
from rich.console import Console
from rich.table import Table

from configtree import ConfigError, FieldFlag, MultiValueCommand, tree_command
from configtree.flags import version_option
from dslr import __version__
from dslr.data import (
    DataConfig,
    SequenceImages,
    TrainingSet,
    concat_sequences,
    load_labelled_sequence,
    load_sequence,
    read_json_object,
)
from dslr.evaluate import PAPER_CARLA64, EvalConfig, evaluate
from dslr.infer import (
    MODELS,
    STAGE_FILES,
    WEIGHTS_DIR,
    WeightsError,
    load_model,
    read_weights,
    shipped_weights_dir,
)
from dslr.lqi import LQIError
from dslr.range_image import RangeImageConfig, RangeImageError
from dslr.seg_eval import SegScores, SequenceSegScores, pooled, score_sequence
from dslr.train import STAGES, RunContext, TrainConfig, check_run_dir, run_stage
from scanio.atomic_files import atomic_file, unwritable_reason
from scanio.errors import InputError
from scanio.kitti import KittiSequence
from scanio.progress import ProgressBars

app = typer.Typer(
    name="dslr",
    help="Train and evaluate the DSLR models (autoencoder, pair discriminator, U-Net, LQI).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root(version: Annotated[bool, version_option(f"dslr {__version__}")] = False) -> None:
    pass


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

DataDir = Annotated[
    Path | None,
    typer.Option(
        "--data",
        help="KITTI-layout root holding the SimTown sequences (sequences/NN/velodyne, velodyne_static, "
        "labels). "
        "Default: $SLAMEVAL_DATA, else the per-user cache where `slameval simulate` writes them.",
        show_default=False,
    ),
]
FramesOpt = Annotated[
    int | None,
    typer.Option(
        "--frames", "-n", "--n-scans", min=1, help="At most this many frames per sequence. Default: all."
    ),
]
StrideOpt = Annotated[int, typer.Option("--stride", min=1, help="Use every N-th frame of each sequence.")]
CacheOpt = Annotated[
    Path | None,
    typer.Option(
        "--cache",
        help="Folder for cached range-image tensors (.npz; a speed-up only). Default: the per-user cache, "
        "$XDG_CACHE_HOME/slameval/dslr-cache or ~/.cache/slameval/dslr-cache (never inside --data). A folder "
        "named here that cannot be written is an error; when the default one cannot be written, a warning "
        "says so and the run goes on without a cache.",
        show_default=False,
    ),
]


class OptionError(ValueError):
    """A file or folder named on the command line that cannot be used; the message names the option."""


def _data_root(data: Path | None) -> Path:
    # the same rule as slameval.data.location.data_root (dslr does not import slameval)
    if data is not None:
        return data
    env = os.environ.get("SLAMEVAL_DATA")
    return Path(env) if env else Path(platformdirs.user_cache_dir("slameval")) / "simtown"


class DslrCommand(MultiValueCommand):
    """A command whose --seq, --uda-seq and --set take several space-separated values (as slameval's)."""

    multi_value_options = ("--seq", "--uda-seq", "--real-seq", "--set", "--stages")


def _check_output_file(path: Path, option: str) -> None:
    """Before the work: `path` can be written (not a folder, in a writable place)."""
    if path.is_dir():
        raise OptionError(f"{option} {path}: is a folder; name a file")
    reason = unwritable_reason(path.parent)
    if reason is not None:
        raise OptionError(f"{option} {path}: cannot write there ({reason})")


def _check_output_folder(folder: Path, option: str) -> None:
    """Before the work: files can be written into `folder`."""
    reason = unwritable_reason(folder)
    if reason is not None:
        raise OptionError(f"{option} {folder}: cannot write there ({reason})")


def _cache_dir(cache: Path | None) -> Path | None:
    """The range-image cache folder: --cache, else the per-user cache (the data root is the user's and may be
    a read-only KITTI copy: never written). An unusable --cache is an error; an unwritable default cache is
    only a lost speed-up: one warning, and None (no caching)."""
    if cache is not None:
        _check_output_folder(cache, "--cache")
        return cache
    folder = Path(platformdirs.user_cache_dir("slameval")) / "dslr-cache"
    reason = unwritable_reason(folder)
    if reason is None:
        return folder
    logging.getLogger(__name__).warning(
        "cannot write the range-image cache %s (%s); going on without it (--cache names another)",
        folder,
        reason,
    )
    return None


def _load(root: Path, ids: list[str], config: DataConfig, cache: Path | None) -> list[SequenceImages]:
    return [load_sequence(root, seq, config, cache) for seq in ids]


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
    _check_output_folder(run_dir, "--run-dir")
    check_run_dir(run_dir)
    real = None
    if stage in ("seg", "all") and config.seg.real.seq:
        if config.seg.real.data is None:
            raise OptionError("--real-seq needs --real-data (seg.real.data): the folder holding them")
        # first: a few real scans, read in seconds, fail before the minutes SimTown's images can take
        real = [load_labelled_sequence(config.seg.real.data, s, DataConfig()) for s in config.seg.real.seq]
    root = _data_root(data)
    cache = _cache_dir(cache)
    data_config = DataConfig(stride=stride, max_frames=frames)
    train_images = _load(root, list(dict.fromkeys(seq)), data_config, cache)
    target = (
        _load(root, list(dict.fromkeys(uda_seq)), data_config, cache) if stage in ("uda", "all") else None
    )
    rows, cols = train_images[0].dynamic.shape[2:4]
    config = config.model_copy(
        update={"autoencoder": config.autoencoder.model_copy(update={"rows": rows, "cols": cols})}
    )
    seg_images = None
    if stage in ("seg", "all") and config.unet.rows == "all":
        seg_config = data_config.model_copy(update={"rows": "all"})
        seg_images = _load(root, list(dict.fromkeys(seq)), seg_config, cache)
    training = TrainingSet.from_sequences(train_images, target, seg_images, real)
    Console(stderr=True).print(f"training {stage} on {training.describe()}")
    with ProgressBars() if progress else nullcontext() as bars:
        run_stage(stage, training, config, RunContext(run_dir, bars))


def _models(weights_dir: Path | None, sensor: str) -> dict:
    """Every network of MODELS whose file exists in `weights_dir` (the sensor's shipped weights when None)."""
    folder = weights_dir or shipped_weights_dir(sensor)
    stage_of = {file: stage for stage, file in STAGE_FILES.items()}
    models = {}
    for name, (file, _) in MODELS.items():
        for path in (folder / file, folder / f"{stage_of[file]}.pt"):  # shipped name, or a run dir's
            if path.exists():
                models[name] = load_model(name, path)
                break
    if not models:
        raise WeightsError(
            f"{folder}: no weights files ({', '.join(sorted({f for f, _ in MODELS.values()}))})"
        )
    return models


def _print_report(report: dict, console: Console) -> None:
    table = Table(title=f"Reconstruction on {report['frames']} held-out frames (paper: CARLA-64)")
    for col in (
        "method",
        "Chamfer m^2/pt",
        "Chamfer sum (paper conv., net units)",
        "EMD m/pt",
        "paper Chamfer",
        "paper EMD",
    ):
        table.add_column(col, justify="right")
    for name, row in report["table"].items():
        paper = PAPER_CARLA64.get(name.split(" (")[0], {}) if "GT-Seg" not in name else {}
        table.add_row(
            name,
            f"{row['chamfer_m2']:.4f}",
            f"{row['chamfer_sum']:.3f}",
            f"{row['emd_m']:.3f}",
            str(paper.get("chamfer", "-")),
            str(paper.get("emd", "-")),
        )
    console.print(table)
    if "discriminator" in report:
        d = report["discriminator"]
        console.print(
            f"DI accuracy on {d['pairs']} held-out pairs: (static, static) {d['static_static']:.3f}, "
            f"(static, dynamic) {d['static_dynamic']:.3f}, balanced {d['balanced']:.3f}"
        )
    if "lqi" in report:
        q = report["lqi"]
        console.print(
            f"LQI Spearman: with noise sigma {q['spearman_noise']:.3f}; with Chamfer of the outputs "
            f"{q['spearman_chamfer']:.3f} ({q['samples_chamfer']} outputs)"
        )
    if "target_lqi" in report:
        console.print(
            "LQI on the target domain (m^2, lower is better): "
            + ", ".join(f"{k} {v:.4f}" for k, v in report["target_lqi"].items())
        )


@app.command(name="eval", cls=DslrCommand)
def eval_command(
    data: DataDir = None,
    seq: Annotated[
        list[str],
        typer.Option(
            "--seq", "-s", help="Held-out evaluation sequences, space-separated (with velodyne_static)."
        ),
    ] = ["05", "00"],  # noqa: B006 (typer needs a list default; it is not mutated)
    uda_seq: Annotated[
        list[str],
        typer.Option(
            "--uda-seq", help="Held-out target-domain sequences for the LQI rows, space-separated ('': none)."
        ),
    ] = ["uda02"],  # noqa: B006 (typer needs a list default; it is not mutated)
    weights_dir: Annotated[
        Path | None,
        typer.Option(
            "--weights-dir",
            help="Folder of weights files (a run dir works). Default: the shipped ones for the "
            "sequences' sensor (dslr/weights/, or dslr/weights/vlp16/ for 16 beams).",
        ),
    ] = None,
    frames: FramesOpt = 30,
    stride: StrideOpt = 10,
    cache: CacheOpt = None,
    emd_points: Annotated[
        int, typer.Option("--emd-points", min=16, help="Points per seeded subsample for the EMD.")
    ] = EvalConfig().emd_points,
    json_out: Annotated[
        Path | None,
        typer.Option(
            "--json", help="Also write the report as JSON here (checked writable first).", show_default=False
        ),
    ] = None,
) -> None:
    """The paper's reconstruction table (Chamfer, EMD: identity, CHCP-AE, DSLR, DSLR++, DSLR-Seg) on held-out
    SimTown sequences, DI accuracy, LQI correlations and the target-domain LQI of DSLR vs DSLR-UDA."""
    if json_out is not None:
        _check_output_file(json_out, "--json")
    root = _data_root(data)
    cache = _cache_dir(cache)
    data_config = DataConfig(stride=stride, max_frames=frames)
    seq, uda_seq = list(dict.fromkeys(seq)), [s for s in dict.fromkeys(uda_seq) if s]
    images = concat_sequences(_load(root, seq, data_config, cache))
    target = concat_sequences(_load(root, uda_seq, data_config, cache)) if uda_seq else None
    models = _models(weights_dir, images.sensor)
    seg_images = None
    if "seg" in models and models["seg"].config.rows == "all":  # the U-Net sees every beam, as in `run`
        seg_images = concat_sequences(_load(root, seq, data_config.model_copy(update={"rows": "all"}), cache))
    config = EvalConfig(emd_points=emd_points)
    ri = RangeImageConfig.for_sensor(images.sensor)  # type: ignore[arg-type]
    report = evaluate(images, target, models, ri, config, seg_images)
    report["sequences"] = {"eval": seq, "target": uda_seq, "frames": frames, "stride": stride}
    _print_report(report, Console())
    if json_out is not None:
        _write_text(json_out, json.dumps(report, indent=2) + "\n")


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
def eval_seg_command(
    data: Annotated[
        Path | None,
        typer.Option(
            "--data",
            help="KITTI-layout root (sequences/NN/velodyne, labels/ when labelled): a SemanticKITTI "
            "download, ../shared/data/semantickitti-frames, or SimTown. Default: $SLAMEVAL_DATA, else the "
            "per-user cache where `slameval simulate` writes SimTown.",
            show_default=False,
        ),
    ] = None,
    seq: Annotated[list[str], typer.Option("--seq", "-s", help="Sequences, space-separated.")] = ["00"],  # noqa: B006
    weights: Annotated[
        Path | None,
        typer.Option(
            "--weights",
            help="U-Net weights file (the shipped seg.pt, or a run dir's seg.pt). Default: the shipped one "
            "for the sequence's sensor.",
            show_default=False,
        ),
    ] = None,
    frames: FramesOpt = None,
    stride: StrideOpt = 1,
    threshold: Annotated[
        float,
        typer.Option(
            "--threshold", min=0.0, max=1.0, help="U-Net probability above which a cell is dynamic."
        ),
    ] = 0.5,
    json_out: Annotated[
        Path | None,
        typer.Option(
            "--json", help="Also write the per-frame and pooled scores as JSON here.", show_default=False
        ),
    ] = None,
    progress: Annotated[bool, typer.Option(help="Draw a progress bar over the frames.")] = True,
) -> None:
    """The U-Net's point-wise segmentation on any KITTI-layout sequence: per frame and pooled, the IoU,
    precision and recall of the movable classes (what it is trained to mark), the share of the moving
    classes' points it marks, and the share of all points it marks (alone, for unlabelled scans)."""
    if json_out is not None:
        _check_output_file(json_out, "--json")
    root = _data_root(data)
    sequences = [KittiSequence(root, s) for s in dict.fromkeys(seq)]
    picked = [list(range(0, len(s), stride))[:frames] for s in sequences]
    results, total, done = [], sum(map(len, picked)), 0
    with ProgressBars() if progress else nullcontext() as bars:

        def frame_done() -> None:
            nonlocal done
            done += 1
            if bars is not None:
                bars("segmenting", done, total)

        for sequence, indices in zip(sequences, picked, strict=True):
            results.append(score_sequence(sequence, indices, weights, threshold, frame_done))
    _print_seg_report(results, Console())
    if json_out is not None:
        report = {
            "weights": str(weights or "shipped"),
            "threshold": threshold,
            "sequences": {
                r.seq: {
                    "frames": {f"{i:06d}": s.summary() for i, s in zip(r.frames, r.scores, strict=True)},
                    "pooled": r.total.summary(),
                }
                for r in results
            },
            "pooled": pooled([s for r in results for s in r.scores]).summary(),
        }
        _write_text(json_out, json.dumps(report, indent=2) + "\n")


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)  # checked writable before the work; atomic_file need not
    with atomic_file(path) as tmp:
        tmp.write_text(text)


def _stage_meta(run_dir: Path, stage: str) -> dict:
    """The record (training data, config) of a run's finished stage file."""
    src = run_dir / f"{stage}.pt"
    if not src.exists():
        raise WeightsError(f"{src}: missing; train it with `dslr train {stage} --run-dir {run_dir}`")
    meta = read_weights(src).get("meta")
    if not isinstance(meta, dict) or not {"data", "config"} <= meta.keys():
        raise WeightsError(f"{src}: no training record (meta with data and config); not a `dslr train` file")
    return meta


@app.command(cls=DslrCommand)
def export(
    run_dir: Annotated[Path, typer.Option("--run-dir", help="The training run to export.")] = Path(
        "runs/dslr"
    ),
    out: Annotated[Path, typer.Option("--out", "-o", help="Destination folder.")] = WEIGHTS_DIR,
    report: Annotated[
        Path | None, typer.Option("--report", help="`dslr eval --json` output to quote in the model cards.")
    ] = None,
    command: Annotated[
        str, typer.Option("--command", help="The command that trained the run, for the model cards.")
    ] = "bash scripts/train_weights.sh",
    stages: Annotated[
        list[str],
        typer.Option("--stages", help=f"The stages to export, space-separated: {', '.join(STAGE_FILES)}."),
    ] = list(STAGE_FILES),  # noqa: B006 (typer needs a list default; it is not mutated)
) -> None:
    """Copy a run's final weights (adv -> dslr.pt, dslr++, uda, chcp-ae, disc, seg, lqi; or --stages) into OUT
    and write a model card (<name>.md) beside each: training command, data ids, config, metrics."""
    unknown = [s for s in stages if s not in STAGE_FILES]
    if unknown:
        known = ", ".join(STAGE_FILES)
        raise OptionError(f"--stages {' '.join(unknown)}: not a stage with weights ({known})")
    # every input is read and the destination checked before anything is copied: no half-done export
    metrics = read_json_object(report, OptionError, f"--report {report}") if report is not None else {}
    metas = {stage: _stage_meta(run_dir, stage) for stage in dict.fromkeys(stages)}
    _check_output_folder(out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    for stage, meta in metas.items():
        file = STAGE_FILES[stage]
        with atomic_file(out / file) as tmp:
            shutil.copyfile(run_dir / f"{stage}.pt", tmp)
        real = meta["config"].get("seg", {}).get("real", {}) if stage == "seg" else {}
        trained_on = "SimTown"
        if real.get("seq"):
            trained_on = f"SimTown and real labelled scans ({real['data']}: {', '.join(real['seq'])})"
        card = [
            f"# {file}: the `{stage}` stage of DSLR (Kumar et al., AAAI 2021), trained on {trained_on}",
            "",
            f"- Training command: `{command}`",
            f"- Data: {json.dumps(meta['data'])}",
            *(
                [f"- Licence of the real training scans and labels: {real['licence']}"]
                if real.get("licence")
                else []
            ),
            f"- Config: `{json.dumps(meta['config'])}`",
            f"- Load: `dslr.infer.load_model(name)` (torch.load(..., weights_only=True)); networks: "
            f"{', '.join(n for n, (f, _) in MODELS.items() if f == file)}",
        ]
        if metrics:
            card.append(f"- Evaluation (`dslr eval`, {json.dumps(metrics.get('sequences', {}))}):")
            card.append("")
            card.append("```json")
            card.append(json.dumps({k: v for k, v in metrics.items() if k != "sequences"}, indent=2))
            card.append("```")
        _write_text(out / file.replace(".pt", ".md"), "\n".join(card) + "\n")
    Console().print(f"exported {len(metas)} weights files and model cards to {out}")


def main() -> None:
    """Console-script entry point: bad input (a missing, unreadable or malformed file, an output that cannot
    be written) is one line on stderr naming the file, and exit code 2; a warning is one line too."""
    logging.basicConfig(format="dslr: warning: %(message)s", level=logging.WARNING)
    try:
        app()
    except (InputError, WeightsError, RangeImageError, LQIError, OptionError, ConfigError) as err:
        _fail(str(err))
    except OSError as err:  # reading the data or writing an output went wrong during the work
        _fail(f"{err.filename}: {err.strerror}" if err.filename else str(err))


def _fail(message: str) -> None:
    print(f"dslr: error: {message}", file=sys.stderr)
    sys.exit(2)


if __name__ == "__main__":
    main()
