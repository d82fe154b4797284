"""AdaBN for the U-Net on real KITTI: its BatchNorm statistics re-estimated on unlabelled real scans.

Adaptive batch normalisation (Li et al., 2016) is the label-free domain adaptation that costs nothing: the
weights stay, only each BatchNorm layer's running mean and variance are recomputed from the target domain's
images. The adaptation scans are real and unlabelled and none of them is a labelled frame: KITTI 00 frames
6-15 of ../shared/data/kitti-00-16 and the 22 scans of ../shared/data/kitti-raw-pcd-22 (another drive).
Prints, for the shipped U-Net and for three adaptations, the pooled IoU / precision / recall of the movable
classes on the five labelled frames of ../shared/data/semantickitti-frames, each frame's IoU, the share of
points marked (the labels': 2.71 %) and the share marked on the sixteen frames of kitti-00-16.

    .venv/bin/python experiments/seg_adabn.py [--data ../shared/data]
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dslr.infer import WindowImage, load_model, segment_image, window_image
from dslr.range_image import RangeImageConfig
from dslr.seg_eval import SegScores, frame_scores, pooled
from slameval.data.sources import open_sequence


def window(points: np.ndarray, config: RangeImageConfig) -> WindowImage:
    """A real scan's window image, its rings inferred as for any KITTI scan."""
    return window_image(points, None, config)


def padded(unet: nn.Module, image: torch.Tensor) -> torch.Tensor:
    """The image padded as segment_image pads it (to the U-Net's down-sampling)."""
    size = 2**unet.config.levels
    rows, cols = image.shape[-2:]
    return nn.functional.pad(image, (0, -cols % size, 0, -rows % size), mode="replicate")


def adapted(unet: nn.Module, images: list[torch.Tensor], one_batch: bool) -> nn.Module:
    """A copy of `unet` whose BatchNorm statistics are those of `images` (the cumulative mean over one pass:
    each image's own statistics averaged, or those of all images as one batch)."""
    model = copy.deepcopy(unet)
    for module in model.modules():
        if isinstance(module, nn.BatchNorm2d):
            module.reset_running_stats()
            module.momentum = None
    model.train()
    with torch.no_grad():
        for batch in [torch.cat(images)] if one_batch else images:
            model(padded(model, batch))
    return model.eval()


def scores(unet: nn.Module, data: Path, config: RangeImageConfig) -> tuple[SegScores, list[float], float]:
    """Pooled scores on the labelled frames, each frame's IoU, the mean share marked on kitti-00-16 (%)."""
    frames = []
    for seq in ("00", "08"):
        sequence = open_sequence(seq, data / "semantickitti-frames")
        for i in range(len(sequence)):
            scan = sequence[i]
            win = window(scan.points, config)
            frames.append(
                frame_scores(win.point_mask(segment_image(unet, win.image)[0].numpy().ravel()), scan.labels)
            )
    unlabelled = open_sequence("00", data / "kitti-00-16")
    marked = []
    for i in range(len(unlabelled)):
        win = window(unlabelled[i].points, config)
        marked.append(100 * float(win.point_mask(segment_image(unet, win.image)[0].numpy().ravel()).mean()))
    return pooled(frames), [f.iou for f in frames], float(np.mean(marked))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("../shared/data"), help="the shared data folder")
    args = parser.parse_args()
    torch.set_num_threads(1)
    unet = load_model("seg", packed=False)  # eager: its batch norms are re-estimated on copies
    config = RangeImageConfig.for_sensor("hdl64")
    config = config.all_rows() if unet.config.rows == "all" else config
    kitti = open_sequence("00", args.data / "kitti-00-16")
    street = open_sequence("pcd", args.data / "kitti-raw-pcd-22" / "pcd")
    kitti_images = [window(kitti[i].points, config).image for i in range(6, len(kitti))]
    street_images = [window(street[i].points, config).image for i in range(len(street))]
    models = {
        "shipped": unet,
        "AdaBN, 32 scans, each its own statistics": adapted(unet, kitti_images + street_images, False),
        "AdaBN, 32 scans as one batch": adapted(unet, kitti_images + street_images, True),
        "AdaBN, kitti-00-16 6-15 as one batch": adapted(unet, kitti_images, True),
    }
    print(
        "U-Net | IoU / P / R (5 labelled frames) | marked % (labels 2.71) | IoU per frame"
        " | kitti-00-16 marked %"
    )
    for label, model in models.items():
        total, ious, marked = scores(model, args.data, config)
        print(
            f"{label} | {total.iou:.3f} / {total.precision:.3f} / {total.recall:.3f} | "
            f"{total.marked_pct:.2f} | {' '.join(f'{v:.3f}' for v in ious)} | {marked:.2f}"
        )


if __name__ == "__main__":
    main()
