"""DSLR training stages on a small generated set of (dynamic, static) range-image pairs: they learn, resume
and write loadable files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dslr.augment import SegAugmentConfig
from dslr.data import SequenceImages, TrainingSet
from dslr.evaluate import EvalConfig, evaluate
from dslr.infer import WeightsError, network_from_weights, read_weights
from dslr.models import Autoencoder, AutoencoderConfig, PairDiscriminator, UNetConfig
from dslr.range_image import RangeImageConfig
from dslr.train import (
    OptimizerConfig,
    RealLabelsConfig,
    RunContext,
    SegStageConfig,
    StageSteps,
    TrainConfig,
    mmd2,
    refine_pairs,
    run_stage,
    train_adversarial,
    train_autoencoder,
    train_discriminator,
)

pytestmark = pytest.mark.torch

ROWS, COLS = 16, 64


def _scene_pairs(n: int, seed: int) -> TrainingSet:
    """n range images (3, ROWS, COLS) in network units (metres / 120) of a street: a wavy wall and the
    ground seen from 1.73 m; the dynamic twin has 1-2 cars (vertical planes 1.5 m high, 5-12 m away)."""
    rng = np.random.default_rng(seed)
    elevation = np.radians(np.linspace(2.0, -24.8, ROWS))[:, None]
    azimuth = np.linspace(-np.pi, np.pi, COLS, endpoint=False)[None, :]
    static, dynamic, masks = [], [], []
    for _ in range(n):
        wall = 15 + 8 * np.sin(3 * azimuth + rng.uniform(0, 2 * np.pi)) + rng.uniform(-3, 3)
        ground = np.where(elevation < 0, 1.73 / np.tan(-np.minimum(elevation, -1e-3)), np.inf)
        horizontal = np.minimum(np.broadcast_to(wall, (ROWS, COLS)), ground)
        car = np.full((ROWS, COLS), np.inf)
        for _ in range(rng.integers(1, 3)):
            c0, width, dist = rng.integers(0, COLS - 8), rng.integers(4, 9), rng.uniform(5, 12)
            z = dist * np.tan(elevation[:, 0])
            rows = (z > -1.73) & (z < -0.23)
            car[np.ix_(rows, np.arange(c0, c0 + width))] = dist
        mask = car < horizontal
        pairs = []
        for h in (horizontal, np.where(mask, car, horizontal)):
            xyz = np.stack([h * np.cos(azimuth), h * np.sin(azimuth), h * np.tan(elevation)], axis=0)
            pairs.append(np.broadcast_to(xyz, (3, ROWS, COLS)) / 120.0)
        static.append(pairs[0])
        dynamic.append(pairs[1])
        masks.append(mask)
    as_tensor = lambda a: torch.tensor(np.array(a), dtype=torch.float32)  # noqa: E731
    return TrainingSet(as_tensor(dynamic), as_tensor(static), as_tensor(masks))


def _tiny_config(**steps: int) -> TrainConfig:
    return TrainConfig(
        autoencoder=AutoencoderConfig(rows=ROWS, cols=COLS, base_channels=8, depth=3, latent_dim=160),
        unet=UNetConfig(base_channels=4, levels=2),
        # the tiny scenes have no clutter to learn from: the plain BCE the margins below were measured with
        seg=SegStageConfig(
            pos_weight_max=20.0, crop_cols=None, augment=SegAugmentConfig(range_noise_m=0.0, clutter_max=0)
        ),
        steps=StageSteps(
            **{
                "ae": 0,
                "disc": 0,
                "adv": 0,
                "chcp_ae": 0,
                "seg": 0,
                "dslr_pp": 0,
                "uda": 0,
                "lqi": 0,
                **steps,
            }
        ),
        optimizer=OptimizerConfig(finetune_lr=2e-3, finetune_beta1=0.5),  # faster on this tiny set
        batch_size=16,
        # the paper's BCE weight: with alpha 1 (the reconstruction loss scaled to these 16 x 64 images) G's
        # encoder barely helped DI, whose loss then sat at ln 2 for 100 to 300+ steps depending on the seed
        # and the CPU's kernels; with 10, DI separates the pairs within 150 steps on every seed tried
        alpha=10.0,
        threads=1,
        checkpoint_every=50,
    )


@pytest.fixture(scope="module")
def pairs() -> TrainingSet:
    return _scene_pairs(48, seed=0)


AE_STEPS, DISC_STEPS, ADV_STEPS = 400, 150, 200
# A training run's outcome moves with the seed and with the CPU's float kernels alike (one seed's disc stage
# gave DI accuracies of 0.58, 0.92 and 0.84 under AVX-512, AVX2 and scalar kernels), so the learning tests
# train the disc and adv stages with each of these seeds and assert what every seed, or the median seed,
# shows by a wide margin.
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def autoencoder(pairs: TrainingSet) -> Autoencoder:
    """The ae stage, trained once (about 5 s): the seeds' disc and adv stages start from it."""
    config = _tiny_config(ae=AE_STEPS)
    return train_autoencoder(pairs.static, pairs.static, config, RunContext(None), "ae", AE_STEPS)


@pytest.fixture(scope="module")
def stages(
    pairs: TrainingSet, autoencoder: Autoencoder
) -> list[tuple[Autoencoder, PairDiscriminator, Autoencoder]]:
    """(G1, DI, G2) of the disc and adv stages trained from `autoencoder` with each of SEEDS (3 s a seed)."""
    out = []
    for seed in SEEDS:
        config = _tiny_config(disc=DISC_STEPS, adv=ADV_STEPS).model_copy(update={"seed": seed})
        ctx = RunContext(None)
        g1, di = train_discriminator(autoencoder, pairs.static, pairs.dynamic, config, ctx)
        out.append((g1, di, train_adversarial(g1, di, pairs.static, pairs.dynamic, config, ctx)))
    return out


def _mse(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor | None = None) -> float:
    """Mean squared error over all cells, or over the cells where mask (N, R, C) is 1."""
    err = ((a - b) ** 2).mean(1)
    return float(err.mean() if mask is None else err[mask > 0.5].mean())


def test_autoencoder_learns_the_scenes(pairs, autoencoder) -> None:
    torch.manual_seed(0)
    untrained = Autoencoder(autoencoder.config).eval()
    with torch.no_grad():
        learned, before = (
            _mse(autoencoder(pairs.static), pairs.static),
            _mse(untrained(pairs.static), pairs.static),
        )
    assert learned < 0.15 * before  # measured 0.017-0.021


def test_discriminator_tells_static_pairs_from_static_dynamic_pairs(pairs, stages) -> None:
    accuracies = []
    for g1, di, _ in stages:
        with torch.no_grad():
            z_s, z_d = g1.encoder(pairs.static), g1.encoder(pairs.dynamic)
            partner = z_s.roll(1, 0)
            static_pairs, mixed_pairs = di(partner, z_s) > 0, di(partner, z_d) < 0
        accuracies.append(0.5 * float(static_pairs.float().mean() + mixed_pairs.float().mean()))
    # chance is 0.5; measured 0.84-0.95 in 12 runs (3 seeds from each of 4 autoencoders, scalar and AVX2)
    assert min(accuracies) > 0.7 and float(np.median(accuracies)) > 0.8, accuracies


def test_adversarial_stage_maps_dynamic_to_static_better_than_the_plain_autoencoder(
    pairs, autoencoder, stages
) -> None:
    cars = pairs.dynamic_mask
    versus_start, versus_plain, versus_plain_cars, versus_input_cars = [], [], [], []
    for g1, _, g2 in stages:
        with torch.no_grad():
            adversarial, start, plain = g2(pairs.dynamic), g1(pairs.dynamic), autoencoder(pairs.dynamic)
        err_cars = _mse(adversarial, pairs.static, cars)
        # where the cars are, G2's encoder in-paints the static background far better than the disc-stage G
        # it starts from (same decoder) and than leaving the cars in
        versus_start.append(err_cars / _mse(start, pairs.static, cars))
        versus_input_cars.append(err_cars / _mse(pairs.dynamic, pairs.static, cars))
        versus_plain.append(_mse(adversarial, pairs.static) / _mse(plain, pairs.static))
        versus_plain_cars.append(err_cars / _mse(plain, pairs.static, cars))
    # measured in 12 runs (3 seeds from each of 4 autoencoders, scalar and AVX2): 0.29-0.56 and 0.12-0.28
    assert max(versus_start) < 0.75, versus_start
    assert max(versus_input_cars) < 0.5, versus_input_cars
    # the plain autoencoder, trained on static scans only, keeps more of the cars; single seeds reached 0.81,
    # the medians 0.36-0.65
    assert float(np.median(versus_plain)) < 0.85, versus_plain
    assert float(np.median(versus_plain_cars)) < 0.85, versus_plain_cars


def test_stages_write_weights_files_logs_and_load_instead_of_retraining(pairs, tmp_path) -> None:
    config = _tiny_config(ae=20, disc=10, adv=10)
    ctx = RunContext(tmp_path)
    run_stage("adv", pairs, config, ctx)
    for stage in ("ae", "disc", "adv"):
        saved = torch.load(tmp_path / f"{stage}.pt", weights_only=True)
        assert saved["meta"]["stage"] == stage
        assert saved["meta"]["data"]["pairs"] == len(pairs.dynamic)
        # the last checkpoint stays, at the stage's final step: resuming from it trains nothing more
        checkpoint = torch.load(tmp_path / stage / "checkpoint.pt", weights_only=True)
        assert checkpoint["step"] == getattr(config.steps, stage)
        header = (tmp_path / stage / "log.csv").read_text().splitlines()[0]
        assert header.startswith("step,mse")
    assert set(torch.load(tmp_path / "disc.pt", weights_only=True)["models"]) == {
        "autoencoder",
        "discriminator",
    }
    # finished: a second call loads in well under the training time, with the same weights
    again = run_stage("adv", pairs, config.model_copy(update={"steps": StageSteps(adv=10_000)}), ctx)
    with torch.no_grad():
        first = run_stage("adv", pairs, config, ctx)["autoencoder"](pairs.dynamic[:2])
        torch.testing.assert_close(again["autoencoder"](pairs.dynamic[:2]), first)


def test_an_interrupted_stage_resumes_to_the_same_weights(pairs, tmp_path) -> None:
    config = _tiny_config().model_copy(update={"checkpoint_every": 3})
    straight = train_autoencoder(pairs.static, pairs.static, config, RunContext(tmp_path / "a"), "ae", 6)
    ctx = RunContext(tmp_path / "b")
    train_autoencoder(pairs.static, pairs.static, config, ctx, "ae", 3)  # "killed" after its checkpoint at 3
    assert torch.load(tmp_path / "b" / "ae" / "checkpoint.pt", weights_only=True)["step"] == 3
    resumed = train_autoencoder(pairs.static, pairs.static, config, ctx, "ae", 6)
    for a, b in zip(straight.state_dict().values(), resumed.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


def test_segmenter_finds_the_cars(pairs) -> None:
    config = _tiny_config(seg=120)
    unet = run_stage("seg", pairs, config, RunContext(None))["unet"]
    with torch.no_grad():
        pred = unet(pairs.dynamic) > 0
    truth = pairs.dynamic_mask > 0.5
    iou = float((pred & truth).sum() / (pred | truth).sum())
    # marking every cell scores 0.04; measured 0.58-0.68 over seeds 0-2, scalar and AVX2 kernels
    assert iou > 0.4


def test_segmenter_learns_from_cropped_augmented_batches_and_segments_whole_images(pairs) -> None:
    config = _tiny_config(seg=150)
    augmented = SegAugmentConfig(mirror=True, rotate=True, range_noise_m=0.02, clutter_max=0)
    seg = SegStageConfig(crop_cols=32, pos_weight_max=20.0, augment=augmented)
    unet = run_stage("seg", pairs, config.model_copy(update={"seg": seg}), RunContext(None))["unet"]
    with torch.no_grad():
        pred = unet(pairs.dynamic) > 0  # the whole 16 x 64 images
    truth = pairs.dynamic_mask > 0.5
    iou = float((pred & truth).sum() / (pred | truth).sum())
    # marking every cell scores 0.04; a U-Net that learnt nothing from the 32-column crops scores about that
    assert iou > 0.3


def test_the_seg_stage_trains_on_its_own_images_when_given() -> None:
    pairs = _scene_pairs(8, seed=5)
    taller = _scene_pairs(8, seed=6)  # stands for the same frames' images of every beam
    data = TrainingSet(pairs.dynamic, pairs.static, pairs.dynamic_mask, seg_dynamic=taller.dynamic[:, :, :8],
                       seg_mask=taller.dynamic_mask[:, :8])  # fmt: skip
    images, masks = data.segmentation()
    assert images.shape[2] == 8 and torch.equal(masks, taller.dynamic_mask[:, :8])
    assert data.describe()["seg_image_shape"] == [3, 8, COLS]
    assert TrainingSet(pairs.dynamic, pairs.static, pairs.dynamic_mask).segmentation()[0] is pairs.dynamic


def _mean_probability(unet: torch.nn.Module, images: torch.Tensor) -> float:
    with torch.no_grad():
        return float(torch.sigmoid(unet(images)).mean())


def test_the_real_fraction_of_each_batch_comes_from_the_real_scans(pairs) -> None:
    # SimTown's masks say nothing is dynamic, the "real" ones that everything is: what the U-Net learns
    # shows where its batches came from
    everything = torch.ones_like(pairs.dynamic_mask)
    simtown = TrainingSet(pairs.dynamic, pairs.static, torch.zeros_like(pairs.dynamic_mask),
                          real_images=pairs.dynamic, real_masks=everything)  # fmt: skip
    config = _tiny_config(seg=150)
    probability = {}
    for fraction in (0.0, 1.0):
        seg = config.seg.model_copy(
            update={"real": RealLabelsConfig(fraction=fraction), "pos_weight_max": 1.0}
        )
        unet = run_stage("seg", simtown, config.model_copy(update={"seg": seg}), RunContext(None))["unet"]
        probability[fraction] = _mean_probability(unet, pairs.dynamic)
    # measured 0.83 and 0.33 at 150 steps (0.74 and 0.44 at 80): they part as the steps go on
    assert probability[1.0] > 0.6 and probability[0.0] < 0.45
    assert "real" not in simtown.describe()  # the set was built by hand, without named real sequences


def test_the_seg_stage_fine_tunes_the_unet_it_is_given(pairs, tmp_path) -> None:
    first = tmp_path / "first"
    run_stage("seg", pairs, _tiny_config(seg=60), RunContext(first))
    pretrained = read_weights(first / "seg.pt")
    unet = network_from_weights(pretrained, "unet", first / "seg.pt")
    config = _tiny_config(seg=0)
    tuned = config.model_copy(update={"seg": config.seg.model_copy(update={"init": first / "seg.pt"})})
    again = run_stage("seg", pairs, tuned, RunContext(None))["unet"]
    with torch.no_grad():
        assert torch.equal(again(pairs.dynamic), unet(pairs.dynamic))  # zero steps: the given U-Net itself
    fresh = run_stage("seg", pairs, config, RunContext(None))["unet"]
    with torch.no_grad():
        assert not torch.allclose(fresh(pairs.dynamic), unet(pairs.dynamic))
    wider = tuned.model_copy(update={"unet": tuned.unet.model_copy(update={"base_channels": 8})})
    with pytest.raises(WeightsError, match="its U-Net .* is not the one `unet` configures"):
        run_stage("seg", pairs, wider, RunContext(None))


def test_refined_pairs_take_only_the_dynamic_cells_from_the_static_scan() -> None:
    static, dynamic = torch.zeros(1, 3, 2, 2), torch.ones(1, 3, 2, 2)
    mask = torch.tensor([[[1.0, 0.0], [0.0, 0.0]]])
    refined = refine_pairs(static, dynamic, mask)
    assert refined[0, :, 0, 0].tolist() == [0.0, 0.0, 0.0]
    assert float(refined.sum()) == 9.0


def test_mmd_separates_shifted_latents() -> None:
    gen = torch.Generator().manual_seed(0)
    x, y = torch.randn(64, 160, generator=gen), torch.randn(64, 160, generator=gen)
    same = float(mmd2(x, y, (0.25, 1.0, 4.0)))
    shifted = float(mmd2(x, y + 0.5, (0.25, 1.0, 4.0)))
    assert shifted > 5 * abs(same)


def test_unknown_stage_is_named() -> None:
    with pytest.raises(ValueError, match="unknown stage 'gan'"):
        run_stage("gan", _scene_pairs(2, 0), _tiny_config(), RunContext(None))


def _as_sequence(pairs: TrainingSet) -> SequenceImages:
    n = len(pairs.dynamic)
    valid = np.ones((n, ROWS, COLS), bool)
    return SequenceImages(
        "synthetic",
        "test",
        np.arange(n),
        pairs.dynamic.numpy(),
        pairs.static.numpy(),
        valid,
        valid,
        pairs.dynamic_mask.numpy() > 0.5,
    )


def test_evaluation_table_rows_and_the_gt_seg_composition(pairs) -> None:
    images = _as_sequence(TrainingSet(pairs.dynamic[:4], pairs.static[:4], pairs.dynamic_mask[:4]))
    ri = RangeImageConfig.for_sensor("vlp16", cols=COLS)  # a 16 x 64 window; only max_range matters here
    config = EvalConfig(emd_points=64)
    # a reconstruction that is exactly the static scan: DSLR and DSLR-Seg (GT) are perfect, identity is not
    oracle = _Oracle(images)
    report = evaluate(images, None, {"dslr": oracle}, ri, config)
    table = report["table"]
    assert set(table) == {"identity", "DSLR", "DSLR-Seg (GT-Seg)"}
    assert table["DSLR"]["chamfer_m2"] == 0.0 and table["DSLR"]["emd_m"] == 0.0
    assert table["DSLR-Seg (GT-Seg)"]["chamfer_m2"] < 0.01 * table["identity"]["chamfer_m2"]
    assert table["identity"]["chamfer_m2"] > 0.1  # cars 3-20 m in front of the wall
    # the cars lie off the static wall (to_static) and hide parts of it (from_static): both terms count
    terms = table["identity"]["chamfer_to_static_m2"], table["identity"]["chamfer_from_static_m2"]
    assert min(terms) > 0 and sum(terms) == pytest.approx(table["identity"]["chamfer_m2"])


def test_evaluation_cuts_the_mask_of_a_unet_of_every_beam_to_the_window(pairs) -> None:
    """A U-Net that sees every beam segments the whole scan and its mask is cut to the window rows, as the
    preprocessors do (it used to run on the window image alone)."""
    images = _as_sequence(TrainingSet(pairs.dynamic[:4], pairs.static[:4], pairs.dynamic_mask[:4]))
    ri = RangeImageConfig(
        rows=ROWS + 8, cols=COLS, window_start=4, window_rows=ROWS, beam_elevations_deg=None
    )
    every_beam = np.ones((4, ROWS + 8, COLS), bool)  # outside the window: everything "dynamic"
    every_beam[:, 4 : 4 + ROWS] = images.dynamic_mask
    seg_images = SequenceImages(
        "synthetic",
        "test",
        images.frames,
        np.zeros((4, 3, ROWS + 8, COLS), np.float32),
        np.zeros((4, 3, ROWS + 8, COLS), np.float32),
        every_beam,
        every_beam,
        every_beam,
    )
    unet = _FixedMask(torch.from_numpy(every_beam))
    report = evaluate(
        images, None, {"dslr": _Oracle(images), "seg": unet}, ri, EvalConfig(emd_points=64), seg_images
    )
    table = report["table"]
    assert table["DSLR-Seg (Model-Seg)"] == table["DSLR-Seg (GT-Seg)"]
    assert table["DSLR-Seg (GT-Seg)"]["chamfer_m2"] < 0.01 * table["identity"]["chamfer_m2"]


class _FixedMask(torch.nn.Module):
    """A U-Net of every beam whose logits mark the given cells (B, R, C) of whatever it is shown."""

    def __init__(self, mask: torch.Tensor) -> None:
        super().__init__()
        self.config = UNetConfig(rows="all", levels=1)
        self.logits = mask.float() * 20 - 10

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.logits[: len(x)]


class _Oracle(torch.nn.Module):
    """Returns the static image of each dynamic input (looked up by identity of the tensor rows)."""

    def __init__(self, images: SequenceImages) -> None:
        super().__init__()
        self.config = AutoencoderConfig(rows=ROWS, cols=COLS, depth=3)
        self.dynamic = torch.from_numpy(images.dynamic)
        self.static = torch.from_numpy(images.static)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        match = (x[:, None] == self.dynamic[None]).flatten(2).all(2).float().argmax(1)
        return self.static[match]
