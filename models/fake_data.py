"""Random observations in the env's layout at a policy's keys: for tests,
benchmarks and smoke runs that need no arena."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from envs.spaces import BASIC, DEPTH_SHAPE, ENV, HEAD_OFFSETS, HEAD_SIZES, LIDAR_SHAPE, MASK_SIZE, OPPONENT
from models.policy import PolicyKeys


def random_head_masks(shape: tuple[int, ...], p_legal: float = 0.6, generator: torch.Generator | None = None):
    """Random 0/1 ``head_masks`` (int8) ``[*shape, MASK_SIZE]`` with at least one legal value per head."""
    masks = torch.rand(*shape, MASK_SIZE, generator=generator) < p_legal
    for o, n in zip(HEAD_OFFSETS, HEAD_SIZES):
        pick = torch.randint(n, shape, generator=generator)
        masks[..., o:o + n].scatter_(-1, pick.unsqueeze(-1), True)
    return masks.to(torch.int8)


def fake_batch(keys: PolicyKeys, batch: tuple[int, ...], lstm_size: int,
               generator: torch.Generator | None = None) -> TensorDict:
    """Observations, masks, ``is_init`` (False) and zero LSTM state for a root batch ``batch``."""
    agents = (*batch, *keys.group_shape)

    def uniform(*shape, low=0.0):
        return torch.rand(*agents, *shape, generator=generator) * (1.0 - low) + low

    parts = {
        "basic": uniform(BASIC.size, low=-1.0),
        "opponent": uniform(OPPONENT.size, low=-1.0),
        "env": uniform(ENV.size, low=-1.0),
        "depth": uniform(*DEPTH_SHAPE),
        "lidar": uniform(*LIDAR_SHAPE),
        "head_masks": random_head_masks(agents, generator=generator),
    }
    td = TensorDict(batch_size=batch)
    for depth in range(1, len(keys.group) + 1):  # the group carries the agent dims, as PettingZooWrapper's does
        td.set(keys.group[:depth], TensorDict(batch_size=agents if depth == len(keys.group) else batch))
    for name, value in parts.items():
        td.set(keys.observation_part(name), value)
    td.set(keys.is_init, torch.zeros(*batch, 1, dtype=torch.bool))
    for name in (keys.hidden, keys.cell):
        td.set(keys.agent(name), torch.zeros(*agents, lstm_size))
    return td
