"""`dslr export`: copy a training run's weights into a folder (the package's by default), each with a model
card."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from pydantic import BaseModel, Field
from rich.console import Console

from configtree import FieldFlag, tree_command
from dslr.cli.app import app
from dslr.cli.options import DslrCommand, OptionError, write_text
from dslr.data import read_json_object
from dslr.infer import MODELS, STAGE_FILES, WEIGHTS_DIR, WeightsError, read_weights
from scanio.atomic_files import atomic_file
from scanio.locations import require_writable_folder


class ExportConfig(BaseModel):
    """Which run's stages `dslr export` copies where, and what the model cards quote."""

    run_dir: Path = Field(Path("runs/dslr"), description="The training run to export.")
    out: Path = Field(WEIGHTS_DIR, description="Destination folder.")
    report: Path | None = Field(None, description="`dslr eval --json` output to quote in the model cards.")
    command: str = Field(
        "bash scripts/train_weights.sh", description="The command that trained the run, for the model cards."
    )
    stages: list[str] = Field(
        list(STAGE_FILES), description=f"The stages to export, space-separated: {', '.join(STAGE_FILES)}."
    )


# The flags of ExportConfig's fields (all of them).
EXPORT_FLAGS = (
    FieldFlag("--run-dir", "run_dir"),
    FieldFlag("--out", "out", aliases=("-o",)),
    FieldFlag("--report", "report"),
    FieldFlag("--command", "command"),
    FieldFlag("--stages", "stages"),
)


def _stage_meta(run_dir: Path, stage: str) -> dict:
    """The record (training data, config) of a run's finished stage file."""
    src = run_dir / f"{stage}.pt"
    if not src.exists():
        raise WeightsError(f"{src}: missing; train it with `dslr train {stage} --run-dir {run_dir}`")
    meta = read_weights(src).get("meta")
    if not isinstance(meta, dict) or not {"data", "config"} <= meta.keys():
        raise WeightsError(f"{src}: no training record (meta with data and config); not a `dslr train` file")
    return meta


def _model_card(stage: str, meta: dict, command: str, metrics: dict) -> str:
    """The model card of a stage's weights file: what trained it on which data, its config and metrics."""
    file = STAGE_FILES[stage]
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
    return "\n".join(card) + "\n"


@app.command(cls=DslrCommand)
@tree_command(ExportConfig, EXPORT_FLAGS)
def export(config: ExportConfig) -> None:
    """Copy a run's final weights (adv -> dslr.pt, dslr++, uda, chcp-ae, disc, seg, lqi; or --stages) into OUT
    and write a model card (<name>.md) beside each: training command, data ids, config, metrics."""
    unknown = [s for s in config.stages if s not in STAGE_FILES]
    if unknown:
        known = ", ".join(STAGE_FILES)
        raise OptionError(f"--stages {' '.join(unknown)}: not a stage with weights ({known})")
    # every input is read and the destination checked before anything is copied: no half-done export
    report = config.report
    metrics = read_json_object(report, OptionError, f"--report {report}") if report is not None else {}
    metas = {stage: _stage_meta(config.run_dir, stage) for stage in dict.fromkeys(config.stages)}
    out = require_writable_folder(config.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    for stage, meta in metas.items():
        file = STAGE_FILES[stage]
        with atomic_file(out / file) as tmp:
            shutil.copyfile(config.run_dir / f"{stage}.pt", tmp)
        write_text(out / file.replace(".pt", ".md"), _model_card(stage, meta, config.command, metrics))
    Console().print(f"exported {len(metas)} weights files and model cards to {out}")
