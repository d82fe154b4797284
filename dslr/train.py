"""The DSLR training stages, on range-image tensors in network units (see dslr.models).

Stages (the paper's method and appendix; `STAGES` lists them in the order `all` runs them):

- ae:      autoencoder G on static scans, MSE(G(s), s).
- disc:    pair discriminator DI trained jointly with G (the paper's dual loss):
           alpha * [BCE(DI(r(s_i), r(s_j)), 1) + BCE(DI(r(s_i), r(d_j)), 0)] + MSE(G(s), s) + MSE(G(d), d),
           with s_i a random other static scan of the batch.
- adv:     G1 = the disc-stage G (frozen), G2 = a copy of it with only its encoder trainable:
           alpha * BCE(DI(r1(s_i), r2(d_j)), 1) + MSE(G2(d_j), s_j), s_j the static scan paired with d_j.
           DSLR = G2.
- chcp-ae: the baseline of Caccia et al.: a fresh autoencoder trained dynamic -> static, MSE(G(d), s) only.
- seg:     U-Net on dynamic scans against the labels' dynamic cells, BCE (positives up-weighted).
- dslr++:  the adv stage on pairs refined with segmentation: target = mask * s + (1 - mask) * d, so only the
           dynamic regions come from the static scan (labels' mask).
- uda:     the adv stage plus lambda * MMD^2 (Gaussian kernels) between G2's latents of source-dynamic and
           target-domain dynamic scans, and alpha * BCE(DI(r1(s_i), r2(k)), 1) for target scans k.
- lqi:     dslr.lqi.train_lqi on clean static scans.

Every optimiser is Adam with weight decay 1e-5; see OptimizerConfig for the learning rates. Each stage writes,
under the run directory, `<stage>/checkpoint.pt` every `checkpoint_every` steps (resumed from when present),
`<stage>/log.csv` (step and losses) and, when done, `<stage>.pt` (the trained networks, `dslr.models`
format); a stage whose `<stage>.pt` exists is loaded instead of trained. All files are written atomically.
"""

from __future__ import annotations

import copy
import csv
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from pydantic import BaseModel, Field, PositiveFloat
from torch import nn

from dslr.augment import SegAugmentConfig, augment
from dslr.data import TrainingSet
from dslr.infer import WeightsError, network_from_weights, read_weights
from dslr.lqi import LQIConfig, lqi_state, train_lqi
from dslr.models import (
    Autoencoder,
    AutoencoderConfig,
    DiscriminatorConfig,
    PairDiscriminator,
    UNet,
    UNetConfig,
    model_state,
)
from scanio.atomic_files import atomic_file
from scanio.progress import Progress

STAGES: tuple[str, ...] = ("ae", "disc", "adv", "chcp-ae", "seg", "dslr++", "uda", "lqi")
# the networks (by role) each finished stage's <stage>.pt holds
STAGE_ROLES: dict[str, tuple[str, ...]] = {
    **{stage: ("autoencoder",) for stage in ("ae", "adv", "chcp-ae", "dslr++", "uda")},
    "disc": ("autoencoder", "discriminator"),
    "seg": ("unet",),
    "lqi": ("lqi",),
}


class OptimizerConfig(BaseModel):
    """Adam. The paper's appendix: lr 6e-4, beta1 0.1, weight decay 1e-5, kept for the stages that fine-tune a
    trained network (disc, adv, dslr++, uda). Networks trained from scratch (ae, chcp-ae, seg) use lr 2e-3 and
    beta1 0.5, which learn faster in our step budget, about 600 times smaller than the paper's 600 epochs
    (docs/results/why-the-defaults/)."""

    lr: float = Field(
        2e-3, gt=0, description="Adam learning rate of the stages trained from scratch (ae, chcp-ae, seg)."
    )
    beta1: float = Field(0.5, ge=0, lt=1, description="Adam beta1 of the stages trained from scratch")
    finetune_lr: float = Field(
        6e-4,
        gt=0,
        description="Adam learning rate of the fine-tuning stages disc, adv, dslr++, uda (paper: 6e-4).",
    )
    finetune_beta1: float = Field(0.1, ge=0, lt=1, description="Adam beta1 of the fine-tuning stages")
    beta2: float = Field(0.999, ge=0, lt=1, description="Adam beta2")
    weight_decay: float = Field(1e-5, ge=0, description="L2 weight decay")


class StageSteps(BaseModel):
    """Optimiser steps per stage (one step = one batch)."""

    ae: int = Field(4000, ge=0, description="Steps of the ae stage.")
    disc: int = Field(600, ge=0, description="Steps of the disc stage.")
    adv: int = Field(500, ge=0, description="Steps of the adv stage.")
    chcp_ae: int = Field(
        5100,
        ge=0,
        description="Steps of the chcp-ae baseline (its budget: ae + disc + adv, every step that trains "
        "DSLR's autoencoder).",
    )
    seg: int = Field(1500, ge=0, description="Steps of the seg stage (U-Net).")
    dslr_pp: int = Field(500, ge=0, description="Steps of the dslr++ stage.")
    uda: int = Field(300, ge=0, description="Steps of the uda stage.")
    lqi: int = Field(500, ge=0, description="Steps of the lqi stage.")


class RealLabelsConfig(BaseModel):
    """Real labelled scans the seg stage trains on besides SimTown's (dslr.data.load_labelled_sequence)."""

    data: Path | None = Field(
        None,
        description="Root of real labelled scans in the KITTI layout (sequences/NN/velodyne, labels), e.g. "
        "../shared/data/semantickitti-mini; None: SimTown only.",
    )
    seq: list[str] = Field([], description="Its training sequences (never the ones measured on).")
    fraction: float = Field(
        0.5, ge=0, le=1, description="Share of each batch drawn from the real scans (1: real scans only)."
    )
    licence: str | None = Field(
        None, description="The real scans' and labels' licence, recorded in the weights' model card."
    )


class SegStageConfig(BaseModel):
    """How the seg stage trains the U-Net, besides its architecture (`unet`) and step count."""

    real: RealLabelsConfig = Field(default_factory=RealLabelsConfig, description="Real labelled scans.")
    init: Path | None = Field(
        None,
        description="A seg.pt to start from instead of a fresh U-Net (pre-training, e.g. on SimTown, then "
        "fine-tuning at optimizer.finetune_lr / finetune_beta1); None: a fresh U-Net at optimizer.lr.",
    )

    pos_weight_max: float = Field(
        1.0,
        gt=0,
        description="Weight of the dynamic cells in the BCE: the training set's static/dynamic cell ratio, "
        "at most this (1: unweighted). A larger weight marks more cells: higher recall, lower precision.",
    )
    augment: SegAugmentConfig = Field(
        default_factory=SegAugmentConfig, description="Random changes to each batch (dslr.augment)."
    )
    crop_cols: int | None = Field(
        128,
        ge=8,
        description="Train on a random window of this many azimuth columns of each batch (the U-Net is "
        "convolutional: it still segments whole scans), a quarter of the time per step at 128 of 512; "
        "None: whole images.",
    )


class TrainConfig(BaseModel):
    """Everything a training run needs besides the data."""

    autoencoder: AutoencoderConfig = AutoencoderConfig()
    discriminator: DiscriminatorConfig = DiscriminatorConfig()
    unet: UNetConfig = UNetConfig()
    seg: SegStageConfig = SegStageConfig()
    lqi: LQIConfig = LQIConfig(threads=1)
    optimizer: OptimizerConfig = OptimizerConfig()
    steps: StageSteps = StageSteps()
    batch_size: int = Field(16, ge=2, description="Range images per step.")
    alpha: float = Field(
        10.0, ge=0, description="Weight of the discriminator's BCE in the dual losses (paper: 10)."
    )
    mmd_lambda: float = Field(
        0.01, ge=0, description="Weight of the MMD^2 term of the uda stage (paper: 0.01)."
    )
    mmd_bandwidths: tuple[PositiveFloat, ...] = Field(
        (0.25, 1.0, 4.0),
        min_length=1,
        description="Gaussian kernel widths, multiples of the median squared latent distance",
    )
    seed: int = Field(0, description="Seeds initialisation and batch sampling.")
    # one thread: more contend for a small machine's cores (docs/results/why-the-defaults/)
    threads: int = Field(1, ge=1, description="torch CPU threads.")
    checkpoint_every: int = Field(100, ge=1, description="Steps between checkpoints (resume points).")
    log_every: int = Field(10, ge=1, description="steps between log.csv rows")


@dataclass
class RunContext:
    """Where a run keeps its files (None: nothing written, nothing resumed) and who hears of each step
    (the stage's name, steps done of its total, the running losses; None: nobody)."""

    run_dir: Path | None = None
    progress: Progress | None = None


def _atomic_save(obj: object, path: Path) -> None:
    with atomic_file(path) as tmp:
        torch.save(obj, tmp)


def _adam(params: list[nn.Parameter], config: OptimizerConfig, finetune: bool) -> torch.optim.Adam:
    lr, beta1 = (config.finetune_lr, config.finetune_beta1) if finetune else (config.lr, config.beta1)
    return torch.optim.Adam(params, lr=lr, betas=(beta1, config.beta2), weight_decay=config.weight_decay)


def _batch(n: int, size: int, generator: torch.Generator) -> torch.Tensor:
    return torch.randint(n, (size,), generator=generator)


StepFn = Callable[[torch.Generator], tuple[torch.Tensor, dict[str, float]]]


def _optimise(
    name: str,
    modules: dict[str, nn.Module],
    params: list[nn.Parameter],
    step_fn: StepFn,
    steps: int,
    config: TrainConfig,
    ctx: RunContext,
    finetune: bool = False,
) -> None:
    """Run `steps` optimiser steps of `step_fn` (it returns the loss and its named parts), resuming from and
    writing `<run_dir>/<name>/checkpoint.pt`; `ctx.progress` hears of each step, with the running (EMA)
    losses."""
    optimizer = _adam(params, config.optimizer, finetune)
    start = 0
    stage_dir = ctx.run_dir / name if ctx.run_dir is not None else None
    checkpoint = stage_dir / "checkpoint.pt" if stage_dir is not None else None
    if checkpoint is not None and checkpoint.exists():
        start = _resume(checkpoint, modules, optimizer)
    running: dict[str, float] = {}
    log_rows: list[dict[str, float]] = []

    def save(step: int) -> None:
        if stage_dir is None:
            return
        state = {
            "modules": {k: m.state_dict() for k, m in modules.items()},
            "optimizer": optimizer.state_dict(),
        }
        _atomic_save({**state, "step": step}, checkpoint)
        if log_rows:
            log = stage_dir / "log.csv"
            new = not log.exists()
            with log.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(log_rows[0]))
                if new:
                    writer.writeheader()
                writer.writerows(log_rows)
            log_rows.clear()

    if ctx.progress:
        ctx.progress(name, start, steps)
    for step in range(start, steps):
        generator = torch.Generator().manual_seed(config.seed * 1_000_003 + step)
        loss, parts = step_fn(generator)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        for key, value in parts.items():
            running[key] = value if key not in running else 0.95 * running[key] + 0.05 * value
        if (step + 1) % config.log_every == 0:
            log_rows.append({"step": step + 1, **parts})
        if ctx.progress:
            ctx.progress(name, step + 1, steps, " ".join(f"{k} {v:.4g}" for k, v in running.items()))
        if (step + 1) % config.checkpoint_every == 0 or step + 1 == steps:
            save(step + 1)


def _resume(checkpoint: Path, modules: dict[str, nn.Module], optimizer: torch.optim.Optimizer) -> int:
    """Load a stage's checkpoint into its networks and optimiser; the step it was written at. Raises
    WeightsError naming the file when it is damaged or was written for other networks (another config)."""
    state = read_weights(checkpoint)
    try:
        for key, module in modules.items():
            module.load_state_dict(state["modules"][key])
        optimizer.load_state_dict(state["optimizer"])
        return int(state["step"])
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise WeightsError(
            f"{checkpoint}: does not fit this stage's networks ({type(err).__name__}: "
            f"{str(err).splitlines()[0] if str(err) else 'no detail'}); delete it to train the stage afresh"
        ) from None


def _finished(name: str, ctx: RunContext) -> dict[str, nn.Module] | None:
    """The networks (by role) of a finished stage, or None. Raises WeightsError naming the stage file when it
    is damaged or lacks one of the stage's networks."""
    path = ctx.run_dir / f"{name}.pt" if ctx.run_dir is not None else None
    if path is None or not path.exists():
        return None
    state = read_weights(path)
    return {role: network_from_weights(state, role, path) for role in STAGE_ROLES[name]}


def check_run_dir(run_dir: Path) -> None:
    """Before the work (loading the data can take minutes): every finished stage file in `run_dir` holds its
    networks and every checkpoint is readable. Raises WeightsError naming the first bad file."""
    ctx = RunContext(run_dir)
    for stage in STAGES:
        _finished(stage, ctx)
        checkpoint = run_dir / stage / "checkpoint.pt"
        if checkpoint.exists():
            read_weights(checkpoint)


def _publish(name: str, networks: dict[str, tuple[nn.Module, str]], ctx: RunContext, meta: dict) -> None:
    if ctx.run_dir is None:
        return
    state = {"models": {k: model_state(m, kind) for k, (m, kind) in networks.items()}, "meta": meta}
    _atomic_save(state, ctx.run_dir / f"{name}.pt")


def mse(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The paper's pixel-wise loss ||x - x_bar||^2: squared error summed over the channels and cells of each
    image (network units squared), averaged over the batch. Summing, not averaging, over the cells keeps it
    on the scale of the discriminator's BCE in the dual losses (a per-cell mean would be ~1e4 times smaller
    and alpha * BCE would swamp it)."""
    return (a - b).pow(2).flatten(1).sum(1).mean()


def _seeded(config: TrainConfig, offset: int) -> None:
    torch.manual_seed(config.seed * 7919 + offset)
    torch.set_num_threads(config.threads)


def train_autoencoder(
    inputs: torch.Tensor, targets: torch.Tensor, config: TrainConfig, ctx: RunContext, name: str, steps: int
) -> Autoencoder:
    """A fresh autoencoder trained to map `inputs` (N, 3, R, C) to `targets` (same shape) with MSE: the ae
    stage (inputs = targets = static scans) and the chcp-ae baseline (dynamic -> static)."""
    _seeded(config, zlib.crc32(name.encode()) % 1000)
    model = Autoencoder(config.autoencoder).train()

    def step(gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        idx = _batch(len(inputs), config.batch_size, gen)
        loss = mse(model(inputs[idx]), targets[idx])
        return loss, {"mse": loss.item()}

    _optimise(name, {"g": model}, list(model.parameters()), step, steps, config, ctx)
    return model.eval()


def train_discriminator(
    autoencoder: Autoencoder,
    static: torch.Tensor,
    dynamic: torch.Tensor,
    config: TrainConfig,
    ctx: RunContext,
) -> tuple[Autoencoder, PairDiscriminator]:
    """The disc stage: DI and a copy of the pre-trained G trained jointly with the dual loss (see the module
    docstring). static[k] and dynamic[k] (N, 3, R, C) are a pair. Returns (G, DI) in eval mode."""
    _seeded(config, 2)
    g = copy.deepcopy(autoencoder).train()
    di = PairDiscriminator(config.discriminator).train()

    def step(gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        idx = _batch(len(static), config.batch_size, gen)
        partner = _batch(len(static), config.batch_size, gen)
        s, d, s_other = static[idx], dynamic[idx], static[partner]
        z = g.encoder(torch.cat([s, d, s_other]))
        z_s, z_d, z_other = z.chunk(3)
        recon = g.decoder(z)
        ae_loss = mse(recon, torch.cat([s, d, s_other]))
        ones, zeros = torch.ones(len(idx)), torch.zeros(len(idx))
        logit_ss, logit_sd = di(z_other, z_s), di(z_other, z_d)
        di_loss = F.binary_cross_entropy_with_logits(logit_ss, ones) + F.binary_cross_entropy_with_logits(
            logit_sd, zeros
        )
        acc = 0.5 * ((logit_ss > 0).float().mean() + (logit_sd < 0).float().mean())
        return config.alpha * di_loss + ae_loss, {
            "mse": ae_loss.item(),
            "bce": di_loss.item(),
            "acc": acc.item(),
        }

    params = list(g.parameters()) + list(di.parameters())
    _optimise("disc", {"g": g, "di": di}, params, step, config.steps.disc, config, ctx, finetune=True)
    return g.eval(), di.eval()


def mmd2(x: torch.Tensor, y: torch.Tensor, bandwidths: tuple[float, ...]) -> torch.Tensor:
    """Unbiased estimate of MMD^2 between samples x (n, k) and y (m, k), n, m >= 2, with a sum of Gaussian
    kernels exp(-|a - b|^2 / (w * m2)), m2 = the median squared pairwise distance of the pooled samples
    (detached), w over `bandwidths`. Near 0 (either sign) for samples of one distribution."""
    pooled = torch.cat([x, y])
    d2 = torch.cdist(pooled, pooled).pow(2)
    scale = d2.detach().median().clamp_min(1e-8)
    k = sum(torch.exp(-d2 / (w * scale)) for w in bandwidths)
    n, m = len(x), len(y)
    k_xx = (k[:n, :n].sum() - k[:n, :n].diagonal().sum()) / (n * (n - 1))
    k_yy = (k[n:, n:].sum() - k[n:, n:].diagonal().sum()) / (m * (m - 1))
    return k_xx + k_yy - 2 * k[:n, n:].mean()


def train_adversarial(
    autoencoder: Autoencoder,
    discriminator: PairDiscriminator,
    static: torch.Tensor,
    dynamic: torch.Tensor,
    config: TrainConfig,
    ctx: RunContext,
    name: str = "adv",
    target_dynamic: torch.Tensor | None = None,
) -> Autoencoder:
    """The adv stage (and dslr++ / uda): G2 = a copy of `autoencoder` whose encoder alone trains so that
    DI(r1(s_i), r2(d)) says "static" and G2(d) reproduces the paired static[k] of dynamic[k].

    With `target_dynamic` (M, 3, R, C), unpaired target-domain dynamic scans (DSLR-UDA), each step adds
    lambda * MMD^2(r2(d), r2(k)) and alpha * BCE(DI(r1(s_i), r2(k)), 1). Returns G2 in eval mode.
    """
    _seeded(config, 3)
    g1 = autoencoder.eval()
    g2 = copy.deepcopy(autoencoder)
    g2.decoder.eval().requires_grad_(False)
    g2.encoder.train()
    discriminator.eval().requires_grad_(False)
    steps = {"adv": config.steps.adv, "dslr++": config.steps.dslr_pp, "uda": config.steps.uda}[name]

    def step(gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        idx = _batch(len(static), config.batch_size, gen)
        partner = _batch(len(static), config.batch_size, gen)
        with torch.no_grad():
            z1 = g1.encoder(static[partner])
        d = dynamic[idx]
        if target_dynamic is not None:
            d = torch.cat([d, target_dynamic[_batch(len(target_dynamic), config.batch_size, gen)]])
        z2 = g2.encoder(d)
        z_d = z2[: len(idx)]
        recon = mse(g2.decoder(z_d), static[idx])
        logits = discriminator(z1.repeat(len(z2) // len(z1), 1), z2)
        adv = F.binary_cross_entropy_with_logits(logits, torch.ones(len(z2)))
        loss = config.alpha * adv + recon
        parts = {"mse": recon.item(), "bce": adv.item()}
        if target_dynamic is not None:
            mmd = mmd2(z_d, z2[len(idx) :], config.mmd_bandwidths)
            loss = loss + config.mmd_lambda * mmd
            parts["mmd2"] = mmd.item()
        return loss, parts

    _optimise(name, {"g2": g2}, list(g2.encoder.parameters()), step, steps, config, ctx, finetune=True)
    return g2.eval()


def refine_pairs(static: torch.Tensor, dynamic: torch.Tensor, dynamic_mask: torch.Tensor) -> torch.Tensor:
    """DSLR++ training targets (N, 3, R, C): the static scan inside the dynamic mask (N, R, C; 1 = dynamic
    cell), the dynamic scan itself elsewhere."""
    mask = dynamic_mask.unsqueeze(1).to(static.dtype)
    return mask * static + (1 - mask) * dynamic


def _initial_unet(config: TrainConfig) -> UNet:
    """A fresh U-Net of `unet`, or that U-Net holding the weights of `seg.init` (WeightsError naming the file
    when it is bad or holds another architecture)."""
    unet = UNet(config.unet)
    if config.seg.init is None:
        return unet
    path = Path(config.seg.init)
    given = network_from_weights(read_weights(path), "unet", path)
    try:
        unet.load_state_dict(given.state_dict())
    except RuntimeError:
        raise WeightsError(f"{path}: its U-Net ({given.config}) is not the one `unet` configures") from None
    return unet


def train_segmenter(
    dynamic: torch.Tensor,
    dynamic_mask: torch.Tensor,
    config: TrainConfig,
    ctx: RunContext,
    real: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> UNet:
    """The seg stage: a U-Net (N, 3, R, C) -> (N, R, C) logits, BCE against `dynamic_mask` (1 = dynamic cell),
    positives weighted by the negative/positive ratio of the training set (at most `seg.pos_weight_max`),
    each batch changed by `seg.augment`. `real`: real labelled images and masks of the same shape, a share
    `seg.real.fraction` of each batch drawn from them."""
    _seeded(config, 4)
    unet = _initial_unet(config).train()
    target = dynamic_mask.float()
    positive = float(target.mean())
    pos_weight = torch.tensor(min(config.seg.pos_weight_max, (1 - positive) / max(positive, 1e-6)))
    n_real = 0 if real is None else round(config.seg.real.fraction * config.batch_size)

    def step(gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        idx = _batch(len(dynamic), config.batch_size - n_real, gen)
        images, masks = dynamic[idx], target[idx] > 0.5
        if n_real:
            real_idx = _batch(len(real[0]), n_real, gen)
            images = torch.cat([images, real[0][real_idx]])
            masks = torch.cat([masks, real[1][real_idx] > 0.5])
        images, masks = augment(images, masks, config.seg.augment, gen)
        crop = config.seg.crop_cols
        if crop is not None and crop < images.shape[-1]:
            left = int(torch.randint(0, images.shape[-1] - crop + 1, (1,), generator=gen))
            images, masks = images[..., left : left + crop], masks[..., left : left + crop]
        logits = unet(images)
        loss = F.binary_cross_entropy_with_logits(logits, masks.float(), pos_weight=pos_weight)
        pred = logits > 0
        iou = (pred & masks).sum() / (pred | masks).sum().clamp_min(1)
        return loss, {"bce": loss.item(), "iou": iou.item()}

    params = list(unet.parameters())
    finetune = config.seg.init is not None
    _optimise("seg", {"unet": unet}, params, step, config.steps.seg, config, ctx, finetune=finetune)
    return unet.eval()


def _train_lqi(static: torch.Tensor, config: TrainConfig, ctx: RunContext) -> nn.Module:
    """The lqi stage: dslr.lqi.train_lqi on the clean static scans, each step (with the running L1 loss)
    told to `ctx.progress` (not resumable: it is the shortest stage)."""
    running: list[float] = []

    def step_done(step: int, loss: float) -> None:
        running.append(loss if not running else 0.95 * running[-1] + 0.05 * loss)
        if ctx.progress:
            ctx.progress("lqi", step, config.steps.lqi, f"l1 {running[-1]:.4g}")

    return train_lqi(static, config.lqi, config.steps.lqi, step_done)


def run_stage(stage: str, data: TrainingSet, config: TrainConfig, ctx: RunContext) -> dict[str, nn.Module]:
    """Train one stage (its prerequisites first, or load them when finished) and return its networks by role:
    ae -> {autoencoder}; disc -> {autoencoder, discriminator}; adv, dslr++, uda, chcp-ae -> {autoencoder};
    seg -> {unet}; lqi -> {lqi}; `all` trains every stage and returns {}."""
    if stage == "all":
        for name in STAGES:
            run_stage(name, data, config, ctx)
        return {}
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}; choose one of {', '.join(STAGES)} or all")
    done = _finished(stage, ctx)
    if done is not None:
        return done
    meta = {"stage": stage, "config": config.model_dump(mode="json"), "data": data.describe()}
    if stage == "ae":
        g = train_autoencoder(data.static, data.static, config, ctx, "ae", config.steps.ae)
        nets = {"autoencoder": (g, "autoencoder")}
    elif stage == "chcp-ae":
        g = train_autoencoder(data.dynamic, data.static, config, ctx, "chcp-ae", config.steps.chcp_ae)
        nets = {"autoencoder": (g, "autoencoder")}
    elif stage == "disc":
        ae = run_stage("ae", data, config, ctx)["autoencoder"]
        g, di = train_discriminator(ae, data.static, data.dynamic, config, ctx)
        nets = {"autoencoder": (g, "autoencoder"), "discriminator": (di, "discriminator")}
    elif stage in ("adv", "dslr++", "uda"):
        disc = run_stage("disc", data, config, ctx)
        static = data.static
        if stage == "dslr++":
            static = refine_pairs(data.static, data.dynamic, data.dynamic_mask)
        target = None
        if stage == "uda":
            if data.target_dynamic is None:
                raise ValueError("stage uda needs target-domain dynamic scans (TrainingSet.target_dynamic)")
            target = data.target_dynamic
        g2 = train_adversarial(
            disc["autoencoder"], disc["discriminator"], static, data.dynamic, config, ctx, stage, target
        )
        nets = {"autoencoder": (g2, "autoencoder")}
    elif stage == "seg":
        unet = train_segmenter(*data.segmentation(), config, ctx, data.real_segmentation())
        nets = {"unet": (unet, "unet")}
    else:
        model = _train_lqi(data.static, config, ctx)
        if ctx.run_dir is not None:
            _atomic_save({"models": {"lqi": lqi_state(model)}, "meta": meta}, ctx.run_dir / "lqi.pt")
        return {"lqi": model}
    _publish(stage, nets, ctx, meta)
    return {role: net for role, (net, _) in nets.items()}
