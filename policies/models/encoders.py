"""Depth encoders: the half-width ResNet-18 with GroupNorm (DD-PPO, the paper's) and the nature CNN.

:func:`build_encoder` makes one by name (:data:`policies.config.ENCODERS`); each maps frames
``[B, C, H, W]`` to ``[B, output_dim]`` features.

ResNet-18: the DD-PPO depth encoder (Wijmans et al. 2019), in plain torch.

The paper's visual encoder is a ResNet-18; it trains with DD-PPO's hyperparameters, whose encoder is
the half-width (32 base planes instead of 64) ResNet with GroupNorm in place of BatchNorm (batch
statistics are meaningless on the correlated frames of a rollout) and a final 3x3 "compression"
convolution that keeps the flattened output near 2048 features whatever the input size. The layout
follows habitat-baselines' ``ResNetEncoder``:

    input [B, C, H, W] -> 2x2 average pool -> 7x7/2 conv, GN, ReLU -> 3x3/2 max pool
    -> 4 stages of 2 BasicBlocks (planes w, 2w, 4w, 8w; strides 1, 2, 2, 2)
    -> 3x3 conv to round(2048 / (h * w)) channels, GN(1), ReLU -> flatten [B, output_dim]

torchvision is not used (not available on the project's machines).
"""

from __future__ import annotations

import torch
from torch import nn

from policies.config import ENCODERS


class ModelError(ValueError):
    """The observations or arguments do not fit the model; the message says what was expected."""


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with GroupNorm and a residual connection (ResNet-18/34 block).

    Parameters
    ----------
    in_planes, planes : input and output channels.
    stride : stride of the first convolution (2 halves height and width).
    groups : GroupNorm groups; must divide ``planes``.
    """

    def __init__(self, in_planes: int, planes: int, stride: int, groups: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_planes, planes, 3, stride=stride, padding=1, bias=False)
        self.norm1 = nn.GroupNorm(groups, planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, padding=1, bias=False)
        self.norm2 = nn.GroupNorm(groups, planes)
        self.relu = nn.ReLU(inplace=True)
        self.downsample: nn.Module = nn.Identity()
        if stride != 1 or in_planes != planes:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_planes, planes, 1, stride=stride, bias=False), nn.GroupNorm(groups, planes)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[B, in_planes, H, W] -> [B, planes, ceil(H / stride), ceil(W / stride)]."""
        out = self.relu(self.norm1(self.conv1(x)))
        out = self.norm2(self.conv2(out))
        return self.relu(out + self.downsample(x))


class ResNetEncoder(nn.Module):
    """DD-PPO style ResNet-18 depth encoder with a flat output.

    Parameters
    ----------
    input_shape : (C, H, W) of the frames it will see (after any augmentation that resizes them).
        Frames must be at least 32x32 pixels (the network downsamples 64x, the pool included).
    base_planes : channels of the first stage, default 32 (DD-PPO's half width; torchvision's is 64).
    blocks : BasicBlocks per stage, default (2, 2, 2, 2) = ResNet-18.
    compressed_features : target size of the flattened output, default 2048 (DD-PPO).

    Attributes
    ----------
    output_dim : int, size of the flat feature vector ``forward`` returns.
    """

    def __init__(
        self,
        input_shape: tuple[int, int, int],
        base_planes: int = 32,
        blocks: tuple[int, ...] = (2, 2, 2, 2),
        compressed_features: int = 2048,
    ) -> None:
        super().__init__()
        channels, height, width = (int(n) for n in input_shape)
        if min(height, width) < 32:
            raise ValueError(f"ResNetEncoder: frames must be at least 32x32 pixels, got {height}x{width}")
        if base_planes < 2 or base_planes % 2:
            raise ValueError(f"ResNetEncoder: base_planes must be an even number >= 2, got {base_planes}")
        groups = base_planes // 2  # DD-PPO: ngroups = baseplanes // 2
        layers: list[nn.Module] = [
            nn.AvgPool2d(2),
            nn.Conv2d(channels, base_planes, 7, stride=2, padding=3, bias=False),
            nn.GroupNorm(groups, base_planes),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
        ]
        in_planes = base_planes
        for stage, count in enumerate(blocks):
            planes = base_planes * 2**stage
            for index in range(count):
                stride = 2 if stage > 0 and index == 0 else 1
                layers.append(BasicBlock(in_planes, planes, stride, groups))
                in_planes = planes
        self.backbone = nn.Sequential(*layers)
        with torch.no_grad():
            _, _, out_h, out_w = self.backbone(torch.zeros(1, channels, height, width)).shape
        compressed = max(1, round(compressed_features / (out_h * out_w)))
        self.compression = nn.Sequential(
            nn.Conv2d(in_planes, compressed, 3, padding=1, bias=False),
            nn.GroupNorm(1, compressed),
            nn.ReLU(inplace=True),
            nn.Flatten(),
        )
        self.output_dim = compressed * out_h * out_w
        for module in self.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[B, C, H, W] float frames -> [B, output_dim] features."""
        return self.compression(self.backbone(x))


class NatureCNN(nn.Module):
    """Three convolutions (width, 2 width, 2 width), kernels 8/4/3, strides 4/2/1, ReLU, flattened.

    The convolutions run in the channels-last memory layout (weights and activations; the output's
    feature order is the usual ``(C, H, W)`` flattening): on a 2-core AVX2 CPU oneDNN's channels-last
    kernels take the 64x64 encoder's forward + backward from 318 to 181 ms per 1,024 frames, the
    first layer (one input channel, 8x8 stride 4) from 170 to 22 ms (``bench/learner_throughput.py``).
    The arithmetic is the same up to the order of floating-point sums.

    Parameters
    ----------
    input_shape : (C, H, W) of the frames it will see; H and W at least 36 pixels.
    width : channels of the first convolution, default 32 (Mnih et al. 2015).
    """

    def __init__(self, input_shape: tuple[int, int, int], width: int = 32) -> None:
        super().__init__()
        channels, height, width_px = (int(n) for n in input_shape)
        if min(height, width_px) < 36:
            raise ModelError(f"nature_cnn encoder: frames must be at least 36x36 pixels, got {height}x{width_px}")
        self.layers = nn.Sequential(
            nn.Conv2d(channels, width, 8, stride=4),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, 2 * width, 4, stride=2),
            nn.ReLU(inplace=True),
            nn.Conv2d(2 * width, 2 * width, 3, stride=1),
            nn.ReLU(inplace=True),
            nn.Flatten(),
        )
        self.layers.to(memory_format=torch.channels_last)  # kept by .to(device) and load_state_dict
        with torch.no_grad():
            self.output_dim = int(self.layers(torch.zeros(1, channels, height, width_px)).shape[1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[B, C, H, W] -> [B, output_dim]."""
        return self.layers(x.contiguous(memory_format=torch.channels_last))


def build_encoder(name: str, input_shape: tuple[int, int, int], width: int) -> nn.Module:
    """The encoder called ``name`` (one of :data:`ENCODERS`) for frames of ``input_shape`` (C, H, W)."""
    if name == "resnet18":
        try:
            return ResNetEncoder(input_shape, base_planes=width)
        except ValueError as error:
            raise ModelError(f"resnet18 encoder: {error}") from None
    if name == "nature_cnn":
        return NatureCNN(input_shape, width)
    raise ModelError(f"unknown encoder {name!r}; valid encoders: {list(ENCODERS)}")
