"""Inference copies of the networks whose convolutions run as single oneDNN calls with prepacked weights.

In eager PyTorch every convolution reorders its weights into oneDNN's blocked layout on each call, and
batch norm and the activation after it are two more passes over the activations. For the DSLR autoencoder
on one 40 x 512 window that is most of its time: the latent 5 x 16 convolution and its transpose reorder
their 160 x 64 x 5 x 16 weights on every pass, and two of the (3, 4)-kernel layers fall back to ATen's
im2col path. Here each convolution (or transposed convolution) takes the batch norm that follows it folded
into its weights and bias, fuses the ReLU / LeakyReLU after that, and holds its weights packed once per
input shape: the forward pass takes less than half the time (docs/results/revisions/, revision 3: the
timings). The outputs are not bit-identical to the eager network (the folded batch norm and oneDNN's
inference kernels sum in another order), by about as much as torch's own scalar and AVX-512 kernels differ
(ATEN_CPU_CAPABILITY); the inference revision that changed them is recorded in runs (dslr.INFERENCE_REVISION).

`packed_for_inference(model)` returns a copy with the same classes, config and forward (so `.encoder` and
`.config` work as before) whose packable convolutions are `PackedConvolution`, activations channels-last
inside and the output row-major; it is a snapshot of the weights, for inference under torch.no_grad /
inference_mode only. Only the autoencoders are loaded packed (dslr.infer): the U-Net's 3 x 3 convolutions
already run through oneDNN in eager mode and gain nothing (docs/results/revisions.md).
Without oneDNN (a torch built without it) it returns the model itself.
"""

from __future__ import annotations

import copy
from contextlib import nullcontext

import torch
from torch import nn

from dslr.models import one_thread

Convolution = nn.Conv2d | nn.ConvTranspose2d
ACTIVATIONS = (nn.ReLU, nn.LeakyReLU)


def packable(conv: Convolution) -> bool:
    """Whether `conv` runs as one oneDNN call here: zero padding given in numbers, no groups (a grouped
    transposed convolution's weights hold out / groups channels each, which the folding does not scale),
    output padding below the stride."""
    plain = conv.padding_mode == "zeros" and not isinstance(conv.padding, str) and conv.groups == 1
    if isinstance(conv, nn.ConvTranspose2d):
        return plain and all(p < s for p, s in zip(conv.output_padding, conv.stride, strict=True))
    return plain


def foldable(norm: nn.Module) -> bool:
    """Whether `norm` is a batch norm with running statistics and affine parameters (eval mode uses them)."""
    return isinstance(norm, nn.BatchNorm2d) and norm.affine and norm.track_running_stats


def _folded(conv: Convolution, norm: nn.BatchNorm2d | None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The weights and bias of `conv` followed by the eval-mode batch norm `norm` (None: conv's own)."""
    weight = conv.weight.detach()
    bias = None if conv.bias is None else conv.bias.detach()
    if norm is None:
        return weight.contiguous(), bias
    scale = norm.weight.detach() / torch.sqrt(norm.running_var + norm.eps)
    shift = norm.bias.detach() - norm.running_mean * scale
    # output channels: dim 0 of a convolution's weights, dim 1 of a transposed convolution's (groups: 1)
    shape = (1, -1, 1, 1) if isinstance(conv, nn.ConvTranspose2d) else (-1, 1, 1, 1)
    return (weight * scale.view(shape)).contiguous(), shift if bias is None else bias * scale + shift


class PackedConvolution(nn.Module):
    """One convolution or transposed convolution, with the batch norm after it folded in and its ReLU /
    LeakyReLU fused, as one oneDNN call; weights packed on the first call with each input shape."""

    def __init__(
        self, conv: Convolution, norm: nn.BatchNorm2d | None = None, activation: nn.Module | None = None
    ) -> None:
        super().__init__()
        with torch.no_grad():
            weight, bias = _folded(conv, norm)
        # buffers, not parameters: nothing here trains; not saved: the network's own state_dict is the truth
        self.register_buffer("weight", weight, persistent=False)
        self.register_buffer("bias", bias, persistent=False)
        self.transposed = isinstance(conv, nn.ConvTranspose2d)
        self.geometry = {
            "padding": list(conv.padding),
            "stride": list(conv.stride),
            "dilation": list(conv.dilation),
            "groups": conv.groups,
        }
        if self.transposed:
            self.geometry["output_padding"] = list(conv.output_padding)
        if isinstance(activation, nn.LeakyReLU):
            self.attr, self.scalars = "leaky_relu", [activation.negative_slope]
        else:
            self.attr, self.scalars = ("relu" if isinstance(activation, nn.ReLU) else "none"), []
        self._packed: dict[tuple[int, ...], torch.Tensor] = {}

    def _packed_weight(self, shape: tuple[int, ...]) -> torch.Tensor:
        if shape not in self._packed:
            g = self.geometry
            with torch.no_grad():
                if self.transposed:
                    self._packed[shape] = torch.ops.mkldnn._reorder_convolution_transpose_weight(
                        self.weight, g["padding"], g["output_padding"], g["stride"], g["dilation"],
                        g["groups"], list(shape),
                    )  # fmt: skip
                else:
                    self._packed[shape] = torch.ops.mkldnn._reorder_convolution_weight(
                        self.weight, g["padding"], g["stride"], g["dilation"], g["groups"], list(shape)
                    )
        return self._packed[shape]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_grad_enabled() and x.requires_grad:
            raise RuntimeError("a packed network is for inference: its oneDNN calls have no gradient")
        # oneDNN's kernels write channels-last (NHWC) outputs and read them fastest: keep that layout inside
        if not x.is_contiguous(memory_format=torch.channels_last):
            x = x.contiguous(memory_format=torch.channels_last)
        # oneDNN blocks a transposed convolution by the thread count: packed and run on one thread
        with one_thread() if self.transposed else nullcontext():
            weight, g = self._packed_weight(tuple(x.shape)), self.geometry
            if self.transposed:
                return torch.ops.mkldnn._convolution_transpose_pointwise(
                    x, weight, self.bias, g["padding"], g["output_padding"], g["stride"], g["dilation"],
                    g["groups"], self.attr, self.scalars, None,
                )  # fmt: skip
            return torch.ops.mkldnn._convolution_pointwise(
                x, weight, self.bias, g["padding"], g["stride"], g["dilation"], g["groups"], self.attr,
                self.scalars, None,
            )  # fmt: skip


def _packed_sequence(layers: list[nn.Module]) -> list[nn.Module]:
    """`layers` with each packable convolution, and the foldable batch norm and the activation right after it,
    as one PackedConvolution; other layers packed inside (`_packed`)."""
    out: list[nn.Module] = []
    i = 0
    while i < len(layers):
        layer = layers[i]
        i += 1
        if not isinstance(layer, Convolution) or not packable(layer):
            out.append(_packed(layer))
            continue
        norm = activation = None
        if i < len(layers) and foldable(layers[i]):
            norm, i = layers[i], i + 1
        if i < len(layers) and isinstance(layers[i], ACTIVATIONS):
            activation, i = layers[i], i + 1
        out.append(PackedConvolution(layer, norm, activation))
    return out


def _packed(module: nn.Module) -> nn.Module:
    """What replaces `module`: a Sequential rebuilt from its packed layers (a subclass, which may have its own
    forward, keeps itself and has its children packed alone), a packable convolution as PackedConvolution,
    anything else itself with its children packed in place."""
    if type(module) is nn.Sequential:
        return nn.Sequential(*_packed_sequence(list(module)))
    if isinstance(module, Convolution) and packable(module):
        return PackedConvolution(module)
    for name, child in module.named_children():
        setattr(module, name, _packed(child))
    return module


def packed_for_inference(model: nn.Module) -> nn.Module:
    """An eval-mode copy of `model` whose convolutions (with the batch norm and activation after each, inside
    a Sequential) are PackedConvolutions; `model` itself when this torch has no oneDNN. Convolutions that
    are not `packable` (groups; circular, reflect, replicate or 'same' / 'valid' padding; a transposed
    convolution's output padding at or beyond its stride) and batch norms that are not `foldable` stay as
    they are. Pack a network, not a packed copy."""
    if not torch.backends.mkldnn.is_available():
        return model
    packed = _packed(copy.deepcopy(model).eval())
    # the network and its parts called alone (an autoencoder's encoder, decoder) give row-major outputs;
    # a Sequential's parts are its layers, which pass channels-last activations on
    parts = () if type(packed) is nn.Sequential else tuple(packed.children())
    for part in (packed, *parts):
        part.register_forward_hook(_row_major_output)
    return packed.requires_grad_(False)


def _row_major_output(module: nn.Module, inputs: tuple[object, ...], output: object) -> object:
    """A tensor output in the row-major layout callers index as numpy arrays; anything else as it is."""
    return output.contiguous() if isinstance(output, torch.Tensor) else output
