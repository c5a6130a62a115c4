"""Pixel encoders: METRA's plain CNN and one exactly equivariant to the horizontal image flip.

Images are NCHW (or flat C·H·W vectors), pixel intensities in [0, 255] of any dtype, mapped to
[-0.5, 0.5] as METRA does. A frame stack is a channel stack: the flip mirrors the width axis
(the last one) and never permutes channels.

The flip group is C2 = DihedralGroup(1) = {e, s}. A flip-equivariant feature map is made of
regular fields: channel pairs (2a, 2a+1) that the flip swaps while mirroring each of them.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from gisd.groups import DihedralGroup, GroupElement, regular_representation
from gisd.nn.cache import AssembledModule


def image_flip(g: GroupElement, x: torch.Tensor) -> torch.Tensor:
    """g·x for an image batch (..., C, H, W): the mirror s flips the width axis, e leaves x alone."""
    return x.flip(-1) if g.flip else x


def _as_images(x: torch.Tensor, shape: tuple[int, int, int], who: str) -> tuple[torch.Tensor, torch.Size]:
    """(N, C, H, W) float images in [-0.5, 0.5], and the leading batch shape to restore."""
    if tuple(x.shape[-3:]) == shape:
        lead = x.shape[:-3]
    elif x.shape[-1] == shape[0] * shape[1] * shape[2]:
        lead = x.shape[:-1]
    else:
        raise ValueError(
            f"{who} expects images of shape (..., {', '.join(map(str, shape))}) or flat vectors of that size, got {tuple(x.shape)}"
        )
    return x.reshape(-1, *shape).float() / 255.0 - 0.5, lead


def _out_size(size: int, kernel: int, stride: int, padding: int) -> int:
    return (size + 2 * padding - kernel) // stride + 1


class PixelEncoder(nn.Module):
    """METRA's pixel encoder: 4 × (conv k4 s2, ELU), channels 48, 96, 192, 384, flattened.

    A 64×64 input gives 31, 14, 6, 2 pixels per side: 384·2·2 = 1536 features.
    """

    def __init__(
        self,
        in_channels: int = 9,
        channels: Sequence[int] = (48, 96, 192, 384),
        kernel_size: int = 4,
        stride: int = 2,
        image_size: int = 64,
        activation=nn.ELU,
    ):
        super().__init__()
        self.image_shape = (in_channels, image_size, image_size)
        layers, c, size = [], in_channels, image_size
        for out in channels:
            layers += [nn.Conv2d(c, out, kernel_size, stride), activation()]
            c, size = out, _out_size(size, kernel_size, stride, 0)
        self.convs = nn.Sequential(*layers)
        self.out_dim = c * size * size

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        images, lead = _as_images(x, self.image_shape, "PixelEncoder")
        return self.convs(images).flatten(1).reshape(*lead, self.out_dim)


class FlipEquivariantConv2d(AssembledModule):
    """A convolution between flip fields: conv(flip x) = flip_fields(conv(x)) for the width mirror.

    Mirroring commutes with a convolution once the kernel is mirrored too,
    conv(flip_w x, K) = flip_w conv(x, flip_w K), provided the sampled windows are placed
    symmetrically ((width + 2·padding - kernel) divisible by stride; the network checks that).
    So with free kernels θ, the output pair of field a from input field b is
        regular input:  [[θ_ab0, θ_ab1], [flip θ_ab1, flip θ_ab0]]  (row = output channel 2a, 2a+1),
        trivial input:  [θ_ab, flip θ_ab]  (plain image channels, mirrored but not permuted).
    The bias is shared by both channels of a field.

    :param in_fields: regular input fields (2 channels each), or plain channels if `trivial_input`.
    :param out_fields: regular output fields; the layer has 2·out_fields output channels.
    """

    def __init__(
        self,
        in_fields: int,
        out_fields: int,
        kernel_size: int,
        stride: int = 1,
        padding: int = 0,
        trivial_input: bool = False,
    ):
        super().__init__()
        self.in_fields, self.out_fields, self.trivial_input = in_fields, out_fields, trivial_input
        self.stride, self.padding = stride, padding
        in_channels = in_fields if trivial_input else 2 * in_fields
        shape = (out_fields, in_fields) if trivial_input else (out_fields, in_fields, 2)
        self.theta = nn.Parameter(torch.empty(*shape, kernel_size, kernel_size))
        self.beta = nn.Parameter(torch.empty(out_fields))
        # nn.Conv2d's default: U(±1/√fan_in) for every kernel entry and the bias
        bound = 1.0 / (in_channels * kernel_size**2) ** 0.5
        nn.init.uniform_(self.theta, -bound, bound)
        nn.init.uniform_(self.beta, -bound, bound)

    def assemble(self) -> tuple[torch.Tensor, torch.Tensor]:
        theta = self.theta
        mirrored = theta.flip(-1) if self.trivial_input else theta.flip(2).flip(-1)  # swap the input pair too
        kernel = torch.stack([theta, mirrored], dim=1)  # (out, 2, in, [2,] k, k)
        k = theta.shape[-1]
        return kernel.reshape(2 * self.out_fields, -1, k, k), self.beta.repeat_interleave(2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        kernel, bias = self.weights()
        if x.shape[-3] != kernel.shape[1]:
            raise ValueError(f"FlipEquivariantConv2d expects {kernel.shape[1]} input channels, got {x.shape[-3]}")
        return F.conv2d(x, kernel, bias, self.stride, self.padding)


class FlipEquivariantCNN(nn.Module):
    """METRA's encoder shape made exactly equivariant to the horizontal image flip.

    enc(flip x) = ρ_out(s) enc(x), with `out_rep` the regular representation of C2 = DihedralGroup(1)
    times out_dim/2, so an EquivariantMLP or InvariantMLP can follow directly.

    Why the crop: with kernel 4 and stride 2, a layer maps mirrored inputs to mirrored outputs only
    when (size + 2·padding - kernel) is divisible by the stride, so that the last window ends at the
    border just as the first begins there. 64 → 31 breaks this at the second layer (31 - 4 is odd).
    Cropping one pixel per side (62 → 30 → 14 → 6 → 2) keeps it at every layer and gives METRA's
    1536 features; padding=1 without crop (64 → 32 → 16 → 8 → 4) works as well. Any other
    combination is checked at construction.

    :param channels: output channels per layer (even: regular fields are channel pairs).
    :param crop: pixels removed from each border of the input before the first layer.
    """

    def __init__(
        self,
        in_channels: int = 9,
        channels: Sequence[int] = (48, 96, 192, 384),
        kernel_size: int = 4,
        stride: int = 2,
        padding: int = 0,
        image_size: int = 64,
        crop: int = 1,
        activation=nn.ELU,
    ):
        super().__init__()
        odd = [c for c in channels if c % 2]
        if odd:
            raise ValueError(
                f"FlipEquivariantCNN: channels {list(channels)} must be even (regular C2 fields are pairs); odd: {odd}"
            )
        self.group = DihedralGroup(1)
        self.image_shape = (in_channels, image_size, image_size)
        self.crop = crop
        size, layers, fields = image_size - 2 * crop, [], None
        for i, out in enumerate(channels):
            if (size + 2 * padding - kernel_size) % stride:
                raise ValueError(
                    f"FlipEquivariantCNN: layer {i + 1} sees width {size}, and ({size} + 2·{padding} - {kernel_size}) is not "
                    f"divisible by stride {stride}, which breaks flip equivariance; change crop, padding or image_size"
                )
            in_fields = in_channels if fields is None else fields
            layers += [
                FlipEquivariantConv2d(in_fields, out // 2, kernel_size, stride, padding, trivial_input=fields is None),
                activation(),
            ]
            fields, size = out // 2, _out_size(size, kernel_size, stride, padding)
        self.convs = nn.Sequential(*layers)
        self.fields, self.out_size = fields, size
        self.out_dim = 2 * fields * size * size
        self.out_rep = regular_representation(self.group) * (self.out_dim // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        images, lead = _as_images(x, self.image_shape, "FlipEquivariantCNN")
        if self.crop:
            images = images[..., self.crop : -self.crop, self.crop : -self.crop]
        f = self.convs(images).unflatten(1, (self.fields, 2))  # (N, fields, 2, H, W)
        # Store the second channel of each pair mirrored: the flip then maps (f0, mirror f1) at every
        # pixel to (f1, mirror f0) at the same pixel, a plain swap, i.e. the regular representation.
        v = torch.stack([f[:, :, 0], f[:, :, 1].flip(-1)], dim=-1)  # (N, fields, H, W, 2)
        return v.reshape(*lead, self.out_dim)
