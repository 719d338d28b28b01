"""Actions as arrays: the range check of the env's fast path, and random legal actions (a baseline player and
the benchmarks' action source)."""

from __future__ import annotations

import numpy as np
from numba import njit

from envs import spaces as sp


@njit(cache=True)
def in_range(actions, sizes):
    """Whether every value of an integer ``(agents, NUM_HEADS)`` array lies in ``[0, sizes[head])``: a
    tenth of what numpy's compare-and-all costs on arrays this small (the env checks every step's)."""
    for a in range(actions.shape[0]):
        for h in range(actions.shape[1]):
            if actions[a, h] < 0 or actions[a, h] >= sizes[h]:
                return False
    return True


@njit(cache=True)
def _pick_legal(masks, uniforms, offsets, sizes, out):
    for a in range(masks.shape[0]):
        for h in range(offsets.shape[0]):
            legal = 0
            for v in range(sizes[h]):
                legal += masks[a, offsets[h] + v]
            pick = int(uniforms[a, h] * legal)
            for v in range(sizes[h]):
                if masks[a, offsets[h] + v]:
                    if pick == 0:
                        out[a, h] = v
                        break
                    pick -= 1


def random_legal_actions(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    """One uniformly random legal value per head for each row of masks (agents, MASK_SIZE)."""
    out = np.zeros((masks.shape[0], sp.NUM_HEADS), dtype=np.int64)
    _pick_legal(masks, rng.random((masks.shape[0], sp.NUM_HEADS)), _OFFSETS, _SIZES, out)
    return out


_OFFSETS = np.array(sp.HEAD_OFFSETS, dtype=np.int64)
_SIZES = np.array(sp.HEAD_SIZES, dtype=np.int64)
