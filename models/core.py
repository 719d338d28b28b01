"""The memory: an LSTM as a tensordict module that follows TorchRL's recurrent
conventions (those of ``torchrl.modules.LSTMModule``) and also handles the
agent dims of a multi-agent group.

``LSTMModule`` folds every batch dim of the tensordict it is given into the
LSTM's batch, which breaks when the features sit under a group
(``("player", ...)``, shape ``[*batch, agents, F]``) while ``is_init`` sits at
the root (``[*batch, 1]``). This module keeps TorchRL's contract and reads the
layout from the tensors instead:

* the hidden state is carried in the tensordict: read at ``hidden_keys``,
  written at ``("next", *hidden_key)``, so ``step_mdp`` hands it to the next
  step; :meth:`make_tensordict_primer` registers it in the env's specs;
* ``is_init`` (from ``torchrl.envs.InitTracker``), at the root or under the
  group, broadcasts over the agent dims;
* sequential mode (collectors): one step; the state is zeroed where
  ``is_init`` is set;
* recurrent mode (``torchrl.modules.set_recurrent_mode(True)``, which every
  TorchRL loss and GAE turn on): the *last dim of the tensordict's batch* is
  time; the LSTM starts from the stored state at the first step and at every
  step where ``is_init`` is set (as ``LSTMModule`` does: the primer stored
  zeros there at collection), and carries its own state in between. Written
  states are the true per-step states.

The cell is written out (one matmul for the input projection of all steps,
a loop over time for the recurrence) so that it runs under ``torch.vmap``,
as GAE calls the value network, and has no data-dependent branch.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.modules import recurrent_mode


def _as_tuple(key: NestedKey) -> tuple[str, ...]:
    return (key,) if isinstance(key, str) else tuple(key)


class RecurrentCore(TensorDictModuleBase):
    """A single-layer LSTM over ``in_key`` features, writing ``out_key``."""

    def __init__(
        self,
        input_size: int,
        hidden_size: int,
        *,
        in_key: NestedKey,
        out_key: NestedKey,
        hidden_keys: tuple[NestedKey, NestedKey],
        is_init_key: NestedKey,
        group_shape: tuple[int, ...],
    ):
        super().__init__()
        self.hidden_size = hidden_size
        self.group_shape = tuple(group_shape)
        h_key, c_key = (_as_tuple(k) for k in hidden_keys)
        self.in_keys = [_as_tuple(in_key), h_key, c_key, _as_tuple(is_init_key)]
        self.out_keys = [_as_tuple(out_key), ("next", *h_key), ("next", *c_key)]
        self.weight_ih = nn.Parameter(torch.empty(4 * hidden_size, input_size))
        self.weight_hh = nn.Parameter(torch.empty(4 * hidden_size, hidden_size))
        self.bias = nn.Parameter(torch.empty(4 * hidden_size))
        bound = 1.0 / math.sqrt(hidden_size)
        for p in (self.weight_ih, self.weight_hh, self.bias):
            nn.init.uniform_(p, -bound, bound)
        with torch.no_grad():  # gates are ordered input, forget, cell, output
            self.bias[hidden_size:2 * hidden_size].fill_(1.0)

    @property
    def recurrent_mode(self) -> bool:
        return bool(recurrent_mode())

    def make_tensordict_primer(self, reset_key: NestedKey = "_reset"):
        """The ``TensorDictPrimer`` that puts zero states in the env's reset and specs.

        ``reset_key``: the env's reset flag the primer follows; the root
        ``"_reset"`` of ``PettingZooWrapper`` (whose group ``("player",
        "_reset")`` would otherwise make the choice ambiguous) and of a
        single-agent env.
        """
        from torchrl.envs.transforms import TensorDictPrimer

        shape = (*self.group_shape, self.hidden_size)
        states = {key[-1]: Unbounded(shape=shape) for key in self.in_keys[1:3]}
        container = self.in_keys[1][:-1]
        if container != self.in_keys[2][:-1]:
            raise ValueError(f"RecurrentCore: the two state keys must share a group, got {self.in_keys[1:3]}")
        # The group's Composite carries the agent dims, as the env's own group
        # spec does; with a shapeless one the env's fake tensordict gets a
        # group of the wrong batch size and collectors cannot stack steps.
        spec = Composite(states, shape=self.group_shape if container else ())
        for name in reversed(container):
            spec = Composite({name: spec})
        return TensorDictPrimer(spec, reset_key=reset_key, expand_specs=True)

    def _cell(self, gates: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        i, f, g, o = gates.chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(o) * torch.tanh(c), c

    def _is_init(self, tensordict: TensorDictBase, lead: torch.Size) -> torch.Tensor:
        key = self.in_keys[3]
        is_init = tensordict.get(key, None)
        if is_init is None:
            raise KeyError(
                f"RecurrentCore needs {key!r} to know where episodes start: add "
                "torchrl.envs.InitTracker() to the env (or set it in a hand-made tensordict)"
            )
        if is_init.shape[-1:] == (1,) and is_init.ndim > tensordict.batch_dims:
            is_init = is_init.squeeze(-1)
        while is_init.ndim < len(lead):  # a root flag covers every agent of the group
            is_init = is_init.unsqueeze(-1)
        return is_init.bool().expand(lead)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        x_key, h_key, c_key, _ = self.in_keys
        x = tensordict.get(x_key)
        lead = x.shape[:-1]
        is_init = self._is_init(tensordict, lead)
        h = tensordict.get(h_key, None)
        c = tensordict.get(c_key, None)
        if h is None or c is None:
            h = c = x.new_zeros(*lead, self.hidden_size)
        gates_x = nn.functional.linear(x, self.weight_ih, self.bias)
        if not self.recurrent_mode:
            keep = ~is_init.unsqueeze(-1)
            h, c = torch.where(keep, h, 0.0), torch.where(keep, c, 0.0)
            h, c = self._cell(gates_x + nn.functional.linear(h, self.weight_hh), c)
            hs, cs = h, c
        else:
            time_dim = tensordict.batch_dims - 1
            if time_dim < 0:
                raise ValueError("RecurrentCore in recurrent mode needs a tensordict whose last batch dim is time")
            restart = is_init.movedim(time_dim, 0)
            gates_x = gates_x.movedim(time_dim, 0)
            stored_h, stored_c = h.movedim(time_dim, 0), c.movedim(time_dim, 0)
            h, c = stored_h[0], stored_c[0]
            hs_list, cs_list = [], []
            for t in range(x.shape[time_dim]):
                r = restart[t].unsqueeze(-1)
                h, c = torch.where(r, stored_h[t], h), torch.where(r, stored_c[t], c)
                h, c = self._cell(gates_x[t] + nn.functional.linear(h, self.weight_hh), c)
                hs_list.append(h)
                cs_list.append(c)
            hs = torch.stack(hs_list, time_dim)
            cs = torch.stack(cs_list, time_dim)
        tensordict.set(self.out_keys[0], hs)
        tensordict.set(self.out_keys[1], hs)
        tensordict.set(self.out_keys[2], cs)
        return tensordict
