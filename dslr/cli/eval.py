"""`dslr eval`: the paper's reconstruction table, DI accuracy and the LQI checks on held-out SimTown
sequences."""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, Field
from rich.console import Console
from rich.table import Table

from configtree import FieldFlag, tree_command
from dslr.cli.app import app
from dslr.cli.options import (
    FRAMES_FLAG,
    SEQ_FLAG,
    CacheFolder,
    DataRoot,
    DslrCommand,
    Frames,
    Stride,
    cache_folder,
    load_sequences,
    write_text,
)
from dslr.data import DataConfig, concat_sequences
from dslr.evaluate import PAPER_CARLA64, EvalConfig, evaluate
from dslr.infer import MODELS, STAGE_FILES, WeightsError, load_model, shipped_weights_dir
from dslr.range_image import RangeImageConfig
from scanio.locations import data_root, require_writable_file


class EvalCommandConfig(BaseModel):
    """What `dslr eval` evaluates (the held-out sequences, the weights) and how (the table's config)."""

    data: DataRoot = None
    seq: list[str] = Field(
        ["05", "00"], description="Held-out evaluation sequences, space-separated (with velodyne_static)."
    )
    uda_seq: list[str] = Field(
        ["uda02"],
        description="Held-out target-domain sequences for the LQI rows, space-separated ('': none).",
    )
    weights_dir: Path | None = Field(
        None,
        description="Folder of weights files (a run dir works). Default: the shipped ones for the sequences' "
        "sensor (dslr/weights/, or dslr/weights/vlp16/ for 16 beams).",
    )
    frames: Frames = 30
    stride: Stride = 10
    cache: CacheFolder = None
    json_report: Path | None = Field(
        None, description="Also write the report as JSON here (checked writable first)."
    )
    table: EvalConfig = Field(default_factory=EvalConfig, description="How the table is computed.")


# The flags of EvalCommandConfig's fields; every other field is reached through --config or --set.
EVAL_FLAGS = (
    FieldFlag("--data", "data"),
    SEQ_FLAG,
    FieldFlag("--uda-seq", "uda_seq"),
    FieldFlag("--weights-dir", "weights_dir"),
    FRAMES_FLAG,
    FieldFlag("--stride", "stride"),
    FieldFlag("--cache", "cache"),
    FieldFlag("--emd-points", "table.emd_points"),
    FieldFlag("--json", "json_report"),
)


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
@tree_command(EvalCommandConfig, EVAL_FLAGS)
def eval_command(config: EvalCommandConfig) -> None:
    """The paper's reconstruction table (Chamfer, EMD: identity, CHCP-AE, DSLR, DSLR++, DSLR-Seg) on held-out
    SimTown sequences, DI accuracy, LQI correlations and the target-domain LQI of DSLR vs DSLR-UDA."""
    if config.json_report is not None:
        require_writable_file(config.json_report, "--json")
    root = data_root(config.data)
    cache = cache_folder(config.cache)
    data_config = DataConfig(stride=config.stride, max_frames=config.frames)
    seq, uda_seq = list(dict.fromkeys(config.seq)), [s for s in dict.fromkeys(config.uda_seq) if s]
    images = concat_sequences(load_sequences(root, seq, data_config, cache))
    target = concat_sequences(load_sequences(root, uda_seq, data_config, cache)) if uda_seq else None
    models = _models(config.weights_dir, images.sensor)
    seg_images = None
    if "seg" in models and models["seg"].config.rows == "all":  # the U-Net sees every beam, as in `run`
        all_rows = data_config.model_copy(update={"rows": "all"})
        seg_images = concat_sequences(load_sequences(root, seq, all_rows, cache))
    ri = RangeImageConfig.for_sensor(images.sensor)  # type: ignore[arg-type]
    report = evaluate(images, target, models, ri, config.table, seg_images)
    report["sequences"] = {"eval": seq, "target": uda_seq, "frames": config.frames, "stride": config.stride}
    _print_report(report, Console())
    if config.json_report is not None:
        write_text(config.json_report, json.dumps(report, indent=2) + "\n")
