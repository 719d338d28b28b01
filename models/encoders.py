"""Feature extraction: one encoder per observation part, then concatenation
and a fusion layer (the paper's multi-modal fusion).

Every encoder takes tensors with any leading (batch, time, agent) dims and
keeps them; the convolutions fold them into one batch dim and back.
"""

from __future__ import annotations

import torch
from torch import nn

from envs.spaces import BASIC, DEPTH_SHAPE, ENV, LIDAR_SHAPE, OPPONENT
from models.config import LIDAR_STRIDE, ModelConfig

# Depth image: the first convolution cuts the image into 4x4 patches (a cheap
# downsampling of the 40 x 80 image to 10 x 20); later ones are 3x3, stride 2.
# Where a gradient is wanted (the learner), the patch convolution runs as a
# linear layer over the patches (the same weights and numbers): on one CPU
# thread oneDNN's weight gradient of a stride-4, one-channel convolution took
# half of a PPO minibatch, the matrix product a fifth of that. Without one
# (collection, evaluation, export) the convolution itself is the faster forward.
DEPTH_PATCH = 4
DEPTH_KERNEL = 3
# Lidar ring: kernel 5 (12.5 degrees at 144 rays), circular padding so that
# the rays either side of the seam are neighbours like any others.
LIDAR_KERNEL = 5


def _conv_out(length: int, kernel: int, stride: int, padding: int) -> int:
    return (length + 2 * padding - kernel) // stride + 1


class ScalarEncoder(nn.Sequential):
    """A feed-forward layer for one flat observation part."""

    def __init__(self, in_features: int, width: int):
        super().__init__(nn.Linear(in_features, width), nn.ReLU())


class DepthEncoder(nn.Module):
    """2-D convolutions over the first-person depth image."""

    def __init__(self, channels: list[int], width: int):
        super().__init__()
        layers: list[nn.Module] = []
        rows, cols = DEPTH_SHAPE
        assert rows % DEPTH_PATCH == 0 and cols % DEPTH_PATCH == 0, "the patches tile the depth image"
        in_channels = 1
        for i, out_channels in enumerate(channels):
            kernel, stride, padding = (DEPTH_PATCH, DEPTH_PATCH, 0) if i == 0 else (DEPTH_KERNEL, 2, 1)
            layers += [nn.Conv2d(in_channels, out_channels, kernel, stride, padding), nn.ReLU()]
            rows, cols = _conv_out(rows, kernel, stride, padding), _conv_out(cols, kernel, stride, padding)
            in_channels = out_channels
        self.convs = nn.Sequential(*layers)
        self.out = nn.Sequential(nn.Linear(in_channels * rows * cols, width), nn.ReLU())

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        lead = depth.shape[:-2]
        depth = depth.float()  # training batches carry it in float16
        if torch.is_grad_enabled():
            x = self._patch_layer(depth)
            for layer in self.convs[1:]:
                x = layer(x)
        else:
            x = self.convs(depth.reshape(-1, 1, *DEPTH_SHAPE))
        return self.out(x.flatten(1)).reshape(*lead, -1)

    def _patch_layer(self, depth: torch.Tensor) -> torch.Tensor:
        """The first convolution, as a linear layer over the image's 4x4 patches."""
        rows, cols = DEPTH_SHAPE
        x = depth.reshape(-1, rows // DEPTH_PATCH, DEPTH_PATCH, cols // DEPTH_PATCH, DEPTH_PATCH)
        patches = x.transpose(2, 3).flatten(3)  # [n, 10, 20, 16]
        patch = self.convs[0]
        # [n, 10, 20, C] seen as [n, C, 10, 20]: channels-last, which the next convolution takes faster too
        return nn.functional.linear(patches, patch.weight.flatten(1), patch.bias).permute(0, 3, 1, 2)


class LidarEncoder(nn.Module):
    """1-D circular convolutions over the lidar ring (rays x channels)."""

    def __init__(self, channels: list[int], width: int):
        super().__init__()
        rays, in_channels = LIDAR_SHAPE
        layers: list[nn.Module] = []
        for out_channels in channels:
            layers += [
                nn.Conv1d(in_channels, out_channels, LIDAR_KERNEL, LIDAR_STRIDE,
                          padding=LIDAR_KERNEL // 2, padding_mode="circular"),
                nn.ReLU(),
            ]
            in_channels = out_channels
            rays //= LIDAR_STRIDE
        self.convs = nn.Sequential(*layers)
        # The ring is flattened, not pooled: where an obstacle lies relative to
        # the view direction matters.
        self.out = nn.Sequential(nn.Linear(in_channels * rays, width), nn.ReLU())
        self.total_stride = LIDAR_STRIDE ** len(channels)

    def conv_features(self, lidar: torch.Tensor) -> torch.Tensor:
        """The convolution features (batch, channels, rays / total_stride) of lidar (batch, rays, channels)."""
        return self.convs(lidar.transpose(-1, -2))

    def forward(self, lidar: torch.Tensor) -> torch.Tensor:
        lead = lidar.shape[:-2]
        x = self.conv_features(lidar.reshape(-1, *LIDAR_SHAPE))
        return self.out(x.flatten(1)).reshape(*lead, -1)


class ObservationEncoder(nn.Module):
    """All five observation parts to one fused feature vector (the LSTM's input)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.basic = ScalarEncoder(BASIC.size, cfg.scalar_width)
        self.opponent = ScalarEncoder(OPPONENT.size, cfg.scalar_width)
        self.env = ScalarEncoder(ENV.size, cfg.scalar_width)
        self.depth = DepthEncoder(cfg.depth_channels, cfg.depth_width)
        self.lidar = LidarEncoder(cfg.lidar_channels, cfg.lidar_width)
        concat = 3 * cfg.scalar_width + cfg.depth_width + cfg.lidar_width
        self.fusion = nn.Sequential(nn.Linear(concat, cfg.fusion_width), nn.ReLU())

    def forward(self, basic, opponent, env, depth, lidar) -> torch.Tensor:
        parts = (self.basic(basic), self.opponent(opponent), self.env(env), self.depth(depth), self.lidar(lidar))
        return self.fusion(torch.cat(parts, dim=-1))
