"""The paper's reconstruction table (Table 1) on held-out SimTown sequences, DI accuracy and LQI checks.

For every evaluation frame, the dynamic scan's network window (see dslr.data) goes through each method and
the result, as points (one per window cell the dynamic scan occupied, metres), is compared with the static
counterpart's window points (one per occupied cell):

- identity:  the dynamic scan itself;
- CHCP-AE, DSLR, DSLR++: the autoencoders (chcp-ae, adv, dslr++ stages);
- DSLR-Seg:  mask * DSLR + (1 - mask) * input, mask = the U-Net's dynamic cells (Model-Seg) and, as a
             reference, the labels' dynamic cells (GT-Seg).

Metrics per frame, averaged over frames:
- chamfer_m2:      dslr.metrics.chamfer_distance(reduction="mean"): mean squared nearest-neighbour distance in
                   each direction, the two added, m^2;
- chamfer_sum:     the paper's convention (reduction="sum": summed over all points, both directions), in
                   network units (metres / 120, squared), the units the networks see;
- emd_m:           Earth Mover's distance per point (reduction="mean"), metres, seeded 1024-point samples.
On the target domain (unpaired, no static ground truth): the LQI (predicted noise variance, m^2; lower is
better) of DSLR and DSLR-UDA outputs. DI accuracy: held-out (static, static) pairs should score > 0.5 and
(static, dynamic) pairs < 0.5, with the disc-stage encoder. LQI Spearman correlations: with the noise level
of Gaussian-corrupted held-out static scans, and with the Chamfer distance of the methods' outputs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from pydantic import BaseModel, Field, NonNegativeFloat
from scipy.stats import spearmanr
from torch import nn

from dslr.data import SequenceImages
from dslr.infer import compose, reconstruct_image, segment_image
from dslr.lqi import lqi_score
from dslr.metrics import chamfer_terms, earth_movers_distance
from dslr.range_image import RangeImageConfig, denormalise

# Table 1 of the paper, CARLA-64 (Chamfer in the paper's unstated units; EMD; LQI).
PAPER_CARLA64 = {
    "CHCP-AE": {"emd": 253.91, "chamfer": 4.05, "lqi": 3.720},
    "DSLR": {"emd": 232.51, "chamfer": 1.00, "lqi": 3.350},
    "DSLR++": {"emd": 205.48, "chamfer": 0.49},
    "DSLR-Seg": {"emd": 150.90, "chamfer": 0.02},
}


class EvalConfig(BaseModel):
    """How the table is computed."""

    emd_points: int = Field(1024, ge=16, description="points per seeded subsample for the EMD")
    seed: int = Field(0, description="seeds the EMD subsamples and the LQI noise")
    seg_threshold: float = Field(
        0.5, gt=0, lt=1, description="U-Net probability above which a cell is dynamic"
    )
    noise_levels_m: tuple[NonNegativeFloat, ...] = Field(
        (0.0, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0),
        description="Gaussian sigmas (m) for the LQI-vs-noise check",
    )
    batch_size: int = Field(16, ge=1, description="images per forward pass")


def _batched(fn: Callable[[torch.Tensor], torch.Tensor], images: torch.Tensor, size: int) -> torch.Tensor:
    return torch.cat([fn(images[k : k + size]) for k in range(0, len(images), size)])


def method_outputs(
    images: SequenceImages,
    models: dict[str, nn.Module],
    config: EvalConfig,
    seg_images: SequenceImages | None = None,
    window: slice = slice(None),
) -> dict[str, torch.Tensor]:
    """Network-unit outputs (N, 3, R, C) of every method available in `models` (roles: chcp-ae, dslr,
    dslr++, seg) on the sequence's dynamic images. seg_images: the same frames' images of every beam, for a
    U-Net that sees them all (dslr.models.UNetConfig.rows), its mask then cut to the `window` rows, as the
    preprocessors do; None: the U-Net runs on the window images."""
    dynamic = torch.from_numpy(images.dynamic)
    out = {"identity": dynamic}
    for name, label in (("chcp-ae", "CHCP-AE"), ("dslr", "DSLR"), ("dslr++", "DSLR++")):
        if name in models:
            out[label] = _batched(
                lambda x, m=models[name]: reconstruct_image(m, x), dynamic, config.batch_size
            )
    if "DSLR" in out:
        gt_mask = torch.from_numpy(images.dynamic_mask)
        if "seg" in models:
            source = dynamic if seg_images is None else torch.from_numpy(seg_images.dynamic)
            mask = _batched(
                lambda x: segment_image(models["seg"], x, config.seg_threshold), source, config.batch_size
            )
            if seg_images is not None:
                mask = mask[:, window]
            out["DSLR-Seg (Model-Seg)"] = compose(out["DSLR"], dynamic, mask)
        out["DSLR-Seg (GT-Seg)"] = compose(out["DSLR"], dynamic, gt_mask)
    return out


def frame_metrics(
    output: np.ndarray,
    valid: np.ndarray,
    static: np.ndarray,
    static_valid: np.ndarray,
    ri: RangeImageConfig,
    config: EvalConfig,
) -> dict[str, float]:
    """Chamfer (m^2 per point; and the paper's sum in network units) and EMD (m per point) between one output
    image (3, R, C) at the cells `valid` (R, C) and the static image at `static_valid`; and the Chamfer's two
    terms, the mean squared distance (m^2) from the output's points to the static scan's nearest
    (`to_static`: how far off the surfaces the output lies) and from the static scan's to the output's
    (`from_static`: what of the scene the output leaves out)."""
    a = denormalise(output, ri)[valid]
    b = denormalise(static, ri)[static_valid]
    to_static, from_static = chamfer_terms(a, b)
    scale = ri.max_range**2
    return {
        "chamfer_m2": float(to_static.mean() + from_static.mean()),
        "chamfer_sum": float(to_static.sum() + from_static.sum()) / scale,
        "chamfer_to_static_m2": float(to_static.mean()),
        "chamfer_from_static_m2": float(from_static.mean()),
        "emd_m": earth_movers_distance(a, b, n=config.emd_points, seed=config.seed, reduction="mean"),
    }


def reconstruction_table(
    outputs: dict[str, torch.Tensor], images: SequenceImages, ri: RangeImageConfig, config: EvalConfig
) -> tuple[dict[str, dict[str, float]], dict[str, list[float]]]:
    """Mean metrics per method over the frames of `images` and each method's per-frame Chamfer (m^2)."""
    table, chamfer = {}, {}
    for name, output in outputs.items():
        rows: dict[str, list[float]] = {}
        for k in range(len(images)):
            metrics = frame_metrics(
                output[k].numpy(),
                images.dynamic_valid[k],
                images.static[k],
                images.static_valid[k],
                ri,
                config,
            )
            for key, value in metrics.items():
                rows.setdefault(key, []).append(value)
        table[name] = {key: float(np.mean(v)) for key, v in rows.items()}
        chamfer[name] = rows["chamfer_m2"]
    return table, chamfer


def discriminator_accuracy(
    images: SequenceImages, autoencoder: nn.Module, discriminator: nn.Module
) -> dict[str, float]:
    """DI accuracy on held-out pairs: (s_i, s_j) should be called static-static (logit > 0) and (s_i, d_j)
    static-dynamic (logit < 0); s_i is the next frame's static scan (a different scan, as in training)."""
    static, dynamic = torch.from_numpy(images.static), torch.from_numpy(images.dynamic)
    with torch.no_grad():
        z_s = _batched(autoencoder.encoder, static, 16)
        z_d = _batched(autoencoder.encoder, dynamic, 16)
        partner = z_s.roll(1, 0)
        ss = float((discriminator(partner, z_s) > 0).float().mean())
        sd = float((discriminator(partner, z_d) < 0).float().mean())
    return {"static_static": ss, "static_dynamic": sd, "balanced": 0.5 * (ss + sd), "pairs": 2 * len(static)}


def lqi_checks(
    images: SequenceImages,
    outputs: dict[str, torch.Tensor],
    chamfer: dict[str, list[float]],
    lqi: nn.Module,
    config: EvalConfig,
) -> dict[str, float]:
    """Spearman correlations of LQI with the noise sigma added to held-out static scans, and with the
    Chamfer distance (m^2) of the methods' outputs (`outputs` and `outputs_chamfer`, frame-aligned)."""
    static = torch.from_numpy(images.static)
    gen = torch.Generator().manual_seed(config.seed)
    sigmas, scores = [], []
    for sigma in config.noise_levels_m:
        noisy = static + torch.randn(static.shape, generator=gen) * (sigma / lqi.config.range_scale_m)
        scores.append(lqi_score(lqi, noisy))
        sigmas.append(np.full(len(static), sigma))
    rho_noise = spearmanr(np.concatenate(sigmas), np.concatenate(scores)).statistic
    cd, lq = [], []
    for name, images in outputs.items():
        cd += chamfer[name]
        lq += list(lqi_score(lqi, images))
    rho_cd = spearmanr(cd, lq).statistic
    return {"spearman_noise": float(rho_noise), "spearman_chamfer": float(rho_cd), "samples_chamfer": len(cd)}


def target_lqi(target: SequenceImages, models: dict[str, nn.Module], config: EvalConfig) -> dict[str, float]:
    """Mean LQI (m^2) on target-domain dynamic scans of the input and of DSLR / DSLR-UDA reconstructions."""
    dynamic = torch.from_numpy(target.dynamic)
    out = {"identity": float(lqi_score(models["lqi"], dynamic).mean())}
    for name, label in (("dslr", "DSLR"), ("dslr-uda", "DSLR-UDA")):
        if name in models:
            recon = _batched(lambda x, m=models[name]: reconstruct_image(m, x), dynamic, config.batch_size)
            out[label] = float(lqi_score(models["lqi"], recon).mean())
    return out


def evaluate(
    images: SequenceImages,
    target: SequenceImages | None,
    models: dict[str, nn.Module],
    ri: RangeImageConfig,
    config: EvalConfig,
    seg_images: SequenceImages | None = None,
) -> dict:
    """The whole report: the reconstruction table on `images` (held-out source-domain frames), DI accuracy,
    the LQI correlations and, with `target`, the target-domain LQI of DSLR vs DSLR-UDA. `models` maps the
    names of dslr.infer.MODELS to networks; missing ones leave their rows out. seg_images: `images`' frames
    with every beam, for a U-Net of every beam (`method_outputs`)."""
    window = slice(ri.window_start, ri.window_start + ri.window_rows)
    outputs = method_outputs(images, models, config, seg_images, window)
    table, chamfer = reconstruction_table(outputs, images, ri, config)
    report: dict = {"frames": len(images), "table": table}
    if "disc" in models and "disc-ae" in models:
        report["discriminator"] = discriminator_accuracy(images, models["disc-ae"], models["disc"])
    if "lqi" in models:
        report["lqi"] = lqi_checks(images, outputs, chamfer, models["lqi"], config)
        if target is not None:
            report["target_lqi"] = target_lqi(target, models, config)
    return report
