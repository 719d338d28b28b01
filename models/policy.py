"""The policy, assembled: encoders -> LSTM core -> auto-regressive masked
heads (actor) and value head (critic), as TorchRL operators.

    policy = build_policy(load_model_config("default"))
    env = env.append_transform(policy.make_tensordict_primer())  # plus InitTracker()
    collector = Collector(env, policy.acting(), ...)
    gae = GAE(gamma=..., lmbda=..., value_network=policy.value)
    gae.set_keys(**policy.keys.advantage_keys())
    loss = policy.ppo_loss(clip_epsilon=0.2, entropy_coeff=0.01)   # a HeadEntropyPPOLoss

Collectors and players act through ``policy.acting()`` (:class:`ActingStep`
over :class:`PolicyStep`, the plain-tensor step that ONNX export traces): the
actor's and the value head's numbers in one module.

``policy.networks`` owns every parameter under stable names: snapshot it with
:func:`models.snapshots.save_policy_weights`. ``policy.actor`` and
``policy.value`` share its encoder and core; ``policy.value_head`` is the
value head alone, reading the core features that the actor has just written.

Inside ``ClipPPOLoss`` the actor runs first (``get_dist`` writes the core
features, with their graph, into the loss's tensordict), then the critic. By
default :meth:`Policy.ppo_loss` gives the loss ``value_head`` as its critic, so
the encoders and the LSTM run once per loss call and get the gradients of
both the policy and the value loss; ``shared_trunk=False`` gives it the full
``value`` network instead (the trunk runs twice, as with TorchRL's
``ActorValueOperator``). Either way compute the advantage before the loss
(``GAE`` over ``policy.value``), not inside it.

The loss is :class:`HeadEntropyPPOLoss`, a ``ClipPPOLoss`` whose entropy
bonus weighs each of the nine heads apart (``entropy_head_coeffs``) and may
normalise each head's entropy by log(its legal values) (``entropy_normalized``);
with neither it is ClipPPOLoss's bonus on the sum of the heads' entropies.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from tensordict.utils import NestedKey
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss

from envs import AGENTS
from envs.spaces import HEAD_NAMES, OBSERVATION_KEYS
from models.config import ModelConfig
from models.core import RecurrentCore
from models.encoders import ObservationEncoder
from models.heads import AutoregressiveHeads, AutoregressiveMaskedHeads, gumbel_noise, normalized_entropy

# The observation parts the encoders read, in ObservationEncoder.forward's order.
ENCODED_PARTS = ("basic", "opponent", "env", "depth", "lidar")
MASKS_PART = "head_masks"
assert set(ENCODED_PARTS) | {MASKS_PART} == set(OBSERVATION_KEYS)


def _nest(prefix: tuple[str, ...], name: str) -> NestedKey:
    return (*prefix, name) if prefix else name


@dataclass(frozen=True)
class PolicyKeys:
    """Where the policy reads and writes in the tensordict.

    Defaults follow TorchRL's ``PettingZooWrapper`` over the arena: agents
    ``player_0`` and ``player_1`` grouped as ``"player"``, so an observation
    part sits at ``("player", "observation", part)`` with shape
    ``[*batch, 2, ...]``, and ``InitTracker``'s ``"is_init"`` at the root.
    ``PolicyKeys.for_group(None)`` gives flat keys for a single-agent tensordict.
    """

    group: tuple[str, ...] = ("player",)  # prefix of everything per agent; () for none
    observation: tuple[str, ...] = ("observation",)  # prefix of the observation parts, inside the group
    # Agent dims of the group (envs.AGENTS), for the primer's specs; the forward
    # pass reads the agent dims from the tensors.
    group_shape: tuple[int, ...] = (len(AGENTS),)
    is_init: NestedKey = "is_init"  # InitTracker's flag; at the root or inside the group
    action: str = "action"
    log_prob: str = "action_log_prob"
    value: str = "state_value"
    hidden: str = "recurrent_state_h"
    cell: str = "recurrent_state_c"
    features: str = "features"  # fused encoder output, the LSTM's input
    core: str = "core"  # LSTM output, read by both heads
    head_input: str = "head_input"  # policy torso output, the distribution's features

    @classmethod
    def for_group(cls, group: str | None, group_shape: tuple[int, ...] | None = None) -> "PolicyKeys":
        if group is None:
            return cls(group=(), group_shape=())
        return cls(group=(group,), group_shape=cls.group_shape if group_shape is None else tuple(group_shape))

    def agent(self, name: str) -> NestedKey:
        """A per-agent key, e.g. ``("player", "action")``."""
        return _nest(self.group, name)

    def next_agent(self, name: str) -> NestedKey:
        """A per-agent key of the next step, e.g. ``("next", "player", "recurrent_state_h")``."""
        return ("next", *self.group, name)

    def observation_part(self, part: str) -> NestedKey:
        return _nest((*self.group, *self.observation), part)

    def advantage_keys(self) -> dict[str, NestedKey]:
        """Keys for ``GAE.set_keys`` and ``ClipPPOLoss.set_keys``: per-agent reward, done, value, advantage."""
        return {name: self.agent(name) for name in ("advantage", "value_target", "reward", "done", "terminated")} | {
            "value": self.agent(self.value)
        }


class PolicyNetworks(nn.Module):
    """Every parameter of the policy, under stable names (the snapshot's layout)."""

    def __init__(self, cfg: ModelConfig, keys: PolicyKeys):
        super().__init__()
        self.encoder = ObservationEncoder(cfg)
        self.core = RecurrentCore(
            cfg.fusion_width,
            cfg.lstm_size,
            in_key=keys.agent(keys.features),
            out_key=keys.agent(keys.core),
            hidden_keys=(keys.agent(keys.hidden), keys.agent(keys.cell)),
            is_init_key=keys.is_init,
            group_shape=keys.group_shape,
        )
        self.heads = AutoregressiveHeads(cfg.lstm_size, cfg.head_width, cfg.head_hidden, cfg.action_rules)
        self.value_head = nn.Sequential(
            nn.Linear(cfg.lstm_size, cfg.value_hidden), nn.ReLU(), nn.Linear(cfg.value_hidden, 1)
        )


@dataclass(frozen=True)
class Policy:
    """The TorchRL operators over one :class:`PolicyNetworks`."""

    networks: PolicyNetworks
    trunk: TensorDictSequential  # obs (+ recurrent state, is_init) -> core features; the shared encoders + LSTM
    actor: ProbabilisticActor  # obs -> action + log-prob (+ next recurrent state); collectors and the loss
    value: TensorDictSequential  # obs -> state value; GAE, evaluation
    value_head: ValueOperator  # core features -> state value; the loss's critic (after the actor)
    keys: PolicyKeys
    config: ModelConfig

    def acting(self) -> TensorDictModule:
        """One decision step for collectors and players: the action, its log-prob, the value and the next
        LSTM state, in one :class:`ActingStep` (the same numbers as ``actor`` + ``value_head``, with a
        fraction of the calls); it never reads a stored action."""
        k = self.keys
        return TensorDictModule(
            ActingStep(self.networks, self.config),
            in_keys=[*(k.observation_part(p) for p in (*ENCODED_PARTS, MASKS_PART)), k.agent(k.hidden),
                     k.agent(k.cell), k.is_init],
            out_keys=[k.agent(k.action), k.agent(k.log_prob), k.agent(k.value), k.next_agent(k.hidden),
                      k.next_agent(k.cell)],
        )

    def make_tensordict_primer(self):
        """The ``TensorDictPrimer`` that adds the LSTM state to the env (append with ``InitTracker``)."""
        return self.networks.core.make_tensordict_primer()

    def ppo_loss(self, shared_trunk: bool = True, entropy_head_coeffs: Mapping[str, float] | None = None,
                 entropy_normalized: bool = False, **kwargs) -> "HeadEntropyPPOLoss":
        """A :class:`HeadEntropyPPOLoss` over this actor and value, keys set for the group; other kwargs go
        to ``ClipPPOLoss`` (``entropy_coeff``: the base weight of the entropy bonus, 0.01 by default).

        ``shared_trunk``: the critic is ``value_head`` over the core features
        the actor computed in the same call (one trunk pass); else the full
        ``value`` network. ``entropy_head_coeffs``: multipliers of
        ``entropy_coeff`` by head name (1 for a head not named);
        ``entropy_normalized``: each head's entropy over log(its legal values).
        The batch must hold the advantage already.
        """
        loss = HeadEntropyPPOLoss(self.actor, self.value_head if shared_trunk else self.value,
                                  head_coeffs=entropy_head_coeffs, entropy_normalized=entropy_normalized, **kwargs)
        loss.set_keys(**self.keys.advantage_keys(), action=self.keys.agent(self.keys.action),
                      sample_log_prob=self.keys.agent(self.keys.log_prob))
        return loss


class HeadEntropyPPOLoss(ClipPPOLoss):
    """``ClipPPOLoss`` with an entropy bonus per action head: ``-sum_h coeff_h * H_h``, averaged over the
    loss mask's valid steps like the other terms.

    ``H_h`` is head ``h``'s entropy given the values of the heads before it (along the stored action), and
    with ``entropy_normalized`` that entropy over log(the head's legal values at the step), 0 where only one
    value is legal (:func:`models.heads.normalized_entropy`): every head's bonus then lies in 0..1, so a head
    of 2 values that is legal on few steps (fire) is not drowned out by heads of 17. ``coeff_h`` is
    ``entropy_coeff * head_coeffs.get(h, 1.0)``.

    Why a subclass: TorchRL already weighs entropies per head when ``entropy_coeff`` is a mapping, but only
    for a ``CompositeDistribution``; the nine heads here are one auto-regressive distribution. Overriding
    ``_get_entropy`` to hand ClipPPOLoss the heads' entropies as a TensorDict lets its own per-head
    weighting (``_weighted_loss_entropy``) and loss mask do the rest, inside the one actor pass the loss makes
    anyway. Computing the bonus in the learner instead (entropy_coeff=0 here) would need the loss's
    distribution, which ClipPPOLoss does not return: a second pass of the LSTM over every minibatch.

    Outputs besides ClipPPOLoss's: ``entropy`` is the sum of the heads' entropies in nats (the joint
    entropy by the chain rule) over the valid steps, whatever the weighting, as with a plain ClipPPOLoss;
    ``head_entropy`` ``[NUM_HEADS]`` each head's mean in nats over the valid steps, and
    ``head_entropy_normalized`` the mean of ``H_h / log(legal values)`` over the valid steps where head
    ``h`` had a choice (1: uniform, 0: deterministic; NaN if it never had one).
    """

    def __init__(self, actor_network, critic_network=None, *, entropy_coeff: float = 0.01,
                 head_coeffs: Mapping[str, float] | None = None, entropy_normalized: bool = False, **kwargs):
        head_coeffs = dict(head_coeffs or {})
        unknown = sorted(set(head_coeffs) - set(HEAD_NAMES))
        if unknown:
            raise ValueError(f"entropy coefficients for unknown heads {unknown}; the heads are {list(HEAD_NAMES)}")
        coeffs = {name: float(entropy_coeff) * float(head_coeffs.get(name, 1.0)) for name in HEAD_NAMES}
        super().__init__(actor_network, critic_network, entropy_coeff=coeffs, **kwargs)
        self.entropy_normalized = entropy_normalized
        self._heads_seen = None  # (entropy, legal counts) of the last _get_entropy, read back by forward

    def _get_entropy(self, dist: AutoregressiveMaskedHeads, adv_shape: torch.Size) -> TensorDictBase:
        entropy, legal_count = dist.head_entropy_and_legal_count()  # [*batch, NUM_HEADS]
        self._heads_seen = (entropy.detach(), legal_count)
        bonus = normalized_entropy(entropy, legal_count) if self.entropy_normalized else entropy
        # One leaf per head, [*batch, 1] like ClipPPOLoss's own entropy; _weighted_loss_entropy weighs them.
        return TensorDict({name: bonus[..., h, None] for h, name in enumerate(HEAD_NAMES)},
                          batch_size=bonus.shape[:-1])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = super().forward(tensordict)
        seen, self._heads_seen = self._heads_seen, None
        if seen is None:  # entropy_bonus=False
            return out
        entropy, legal_count = seen
        valid = torch.ones_like(entropy[..., 0], dtype=torch.bool)
        for key in self._loss_mask_keys():
            mask = tensordict.get(key, None)
            if mask is not None:
                valid = valid & self._expand_loss_mask(mask.bool(), valid)
        valid = valid.unsqueeze(-1).expand_as(entropy)
        steps = valid.sum(tuple(range(valid.ndim - 1))).clamp_min(1)
        head_mean = torch.where(valid, entropy, 0.0).sum(tuple(range(entropy.ndim - 1))) / steps
        out.set("entropy", head_mean.sum())
        out.set("head_entropy", head_mean)
        choice = valid & (legal_count > 1)
        norm = torch.where(choice, normalized_entropy(entropy, legal_count), 0.0).sum(tuple(range(entropy.ndim - 1)))
        out.set("head_entropy_normalized", norm / choice.sum(tuple(range(choice.ndim - 1))))  # 0/0: NaN
        return out


class PolicyStep(nn.Module):
    """One decision step of the policy on plain tensors, sharing ``networks``' modules (no copies).

    ``forward(basic, opponent, env, depth, lidar, head_masks, h, c, noise)`` ->
    ``(action, log_prob, value, h_out, c_out)``: the LSTM one step from ``(h, c)``, the nine heads
    decoded by Gumbel-max over ``noise`` (standard Gumbel samples ``[*, NUM_HEADS, MAX_HEAD]``; ``None``
    or zeros: greedy), ``log_prob`` per head. Any leading dims. ONNX export traces this module
    (``models/export.py``); :class:`ActingStep` runs it in collection and evaluation.
    """

    def __init__(self, networks: PolicyNetworks):
        super().__init__()
        self.encoder = networks.encoder
        self.core = networks.core
        self.heads = networks.heads
        self.value_head = networks.value_head

    def forward(self, basic, opponent, env, depth, lidar, head_masks, h, c, noise=None):
        features = self.encoder(basic, opponent, env, depth, lidar)
        core = self.core
        gates = nn.functional.linear(features, core.weight_ih, core.bias) + nn.functional.linear(h, core.weight_hh)
        h_out, c_out = core._cell(gates, c)
        action, log_prob = self.heads.decode(self.heads(h_out), head_masks > 0.5, noise)
        value = self.value_head(h_out).squeeze(-1)
        return action, log_prob, value, h_out, c_out


class ActingStep(nn.Module):
    """:class:`PolicyStep` as a collector acts: the LSTM state zeroed where ``is_init`` (a match starts),
    actions sampled under ``ExplorationType.RANDOM`` (what TorchRL's collectors set) and greedy under any
    other exploration type or none (as ``ProbabilisticActor``'s default), the heads' log-probs summed.

    It runs the step through onnxruntime (``models.export.StepSession``, the graph ``league.export``
    writes, fed the networks' weights at every call), about three times faster than torch at a collector's
    batch of a few dozen agents; the noise is drawn from torch's global stream, which the collectors seed.

    Why not ``actor`` + ``value_head``: the same numbers, but TorchRL's probabilistic actor and the
    tensordict plumbing between five modules cost more than the network itself at a collector's batch
    of a few dozen agents (``benchmarks/policy.py``, "acting step").
    """

    def __init__(self, networks: PolicyNetworks, config: ModelConfig):
        super().__init__()
        self.step = PolicyStep(networks)
        self.config = config

    def forward(self, basic, opponent, env, depth, lidar, head_masks, h, c, is_init):
        from models.export import INPUTS, NOISE_SHAPE, step_session

        keep = ~is_init.bool()  # at the root ([*batch, 1]) or per agent: broadcast over the group and state
        while keep.ndim < h.ndim:
            keep = keep.unsqueeze(-1)
        h, c = torch.where(keep, h, 0.0), torch.where(keep, c, 0.0)
        lead = h.shape[:-1]  # the graph has one batch axis: every leading axis is folded into it
        if exploration_type() == ExplorationType.RANDOM:
            noise = gumbel_noise(lead)
        else:
            noise = torch.zeros(*lead, *NOISE_SHAPE)
        tensors = (basic, opponent, env, depth, lidar, head_masks, h, c, noise)
        inputs = {name: np.ascontiguousarray(t.reshape(-1, *t.shape[len(lead):]).numpy(), np.float32)
                  for name, t in zip(INPUTS, tensors)}
        action, log_prob, value, h_out, c_out = (
            torch.from_numpy(out).reshape(*lead, *out.shape[1:])
            for out in step_session(self.config).run(self.step, inputs))
        return action, log_prob.sum(-1), value.unsqueeze(-1), h_out, c_out


def _actor(module: TensorDictSequential, networks: PolicyNetworks, keys: PolicyKeys) -> ProbabilisticActor:
    """The heads' distribution over ``module``'s features; it reads a stored ``action`` where there is one
    (the loss scores it)."""
    in_keys = {"features": keys.agent(keys.head_input), "head_masks": keys.observation_part(MASKS_PART),
               "action": keys.agent(keys.action)}
    return ProbabilisticActor(
        module,
        in_keys=in_keys,
        out_keys=[keys.agent(keys.action)],
        distribution_class=AutoregressiveMaskedHeads,
        distribution_kwargs={"heads": networks.heads},
        return_log_prob=True,
        log_prob_key=keys.agent(keys.log_prob),
    )


def build_policy(cfg: ModelConfig | None = None, keys: PolicyKeys | None = None) -> Policy:
    """The networks of ``cfg`` wrapped as a ``ProbabilisticActor`` and a value operator at ``keys``."""
    cfg = ModelConfig() if cfg is None else cfg
    keys = PolicyKeys() if keys is None else keys
    networks = PolicyNetworks(cfg, keys)
    encoder = TensorDictModule(
        networks.encoder,
        in_keys=[keys.observation_part(part) for part in ENCODED_PARTS],
        out_keys=[keys.agent(keys.features)],
    )
    trunk = TensorDictSequential(encoder, networks.core)
    torso = TensorDictModule(networks.heads, in_keys=[keys.agent(keys.core)], out_keys=[keys.agent(keys.head_input)])
    actor = _actor(TensorDictSequential(trunk, torso), networks, keys)
    value_head = ValueOperator(networks.value_head, in_keys=[keys.agent(keys.core)], out_keys=[keys.agent(keys.value)])
    value = TensorDictSequential(trunk, value_head)
    return Policy(networks=networks, trunk=trunk, actor=actor, value=value, value_head=value_head, keys=keys,
                  config=cfg)
