"""The policy, assembled: encoders -> LSTM core -> auto-regressive masked
heads (actor) and value head (critic), as TorchRL operators.

    policy = build_policy(load_model_config("default"))
    env = env.append_transform(policy.make_tensordict_primer())  # plus InitTracker()
    collector = Collector(env, policy.actor, ...)
    gae = GAE(gamma=..., lmbda=..., value_network=policy.value)
    gae.set_keys(**policy.keys.advantage_keys())
    loss = policy.ppo_loss(clip_epsilon=0.2, entropy_coeff=0.01)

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
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict.nn import TensorDictModule, TensorDictSequential
from tensordict.utils import NestedKey
from torch import nn
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss

from envs import AGENTS
from envs.spaces import OBSERVATION_KEYS
from models.config import ModelConfig
from models.core import RecurrentCore
from models.encoders import ObservationEncoder
from models.heads import AutoregressiveHeads, AutoregressiveMaskedHeads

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

    def sampling_actor(self) -> ProbabilisticActor:
        """The actor for collection: the same modules, but it never reads a stored action, so a
        step's leftover action costs no teacher-forced pass."""
        return _actor(self.actor.module[0], self.networks, self.keys, teacher_forced=False)

    def make_tensordict_primer(self):
        """The ``TensorDictPrimer`` that adds the LSTM state to the env (append with ``InitTracker``)."""
        return self.networks.core.make_tensordict_primer()

    def ppo_loss(self, shared_trunk: bool = True, **kwargs) -> ClipPPOLoss:
        """A ``ClipPPOLoss`` over this actor and value, keys set for the group; kwargs go to ClipPPOLoss.

        ``shared_trunk``: the critic is ``value_head`` over the core features
        the actor computed in the same call (one trunk pass); else the full
        ``value`` network. The batch must hold the advantage already.
        """
        loss = ClipPPOLoss(self.actor, self.value_head if shared_trunk else self.value, **kwargs)
        loss.set_keys(**self.keys.advantage_keys(), action=self.keys.agent(self.keys.action),
                      sample_log_prob=self.keys.agent(self.keys.log_prob))
        return loss


def _actor(module: TensorDictSequential, networks: PolicyNetworks, keys: PolicyKeys,
           teacher_forced: bool) -> ProbabilisticActor:
    """The heads' distribution over ``module``'s features; ``teacher_forced``: it also reads a stored
    ``action`` (the loss scores it), else it only samples (collection: no teacher-forced pass)."""
    in_keys = {"features": keys.agent(keys.head_input), "head_masks": keys.observation_part(MASKS_PART)}
    if teacher_forced:
        in_keys["action"] = keys.agent(keys.action)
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
    actor = _actor(TensorDictSequential(trunk, torso), networks, keys, teacher_forced=True)
    value_head = ValueOperator(networks.value_head, in_keys=[keys.agent(keys.core)], out_keys=[keys.agent(keys.value)])
    value = TensorDictSequential(trunk, value_head)
    return Policy(networks=networks, trunk=trunk, actor=actor, value=value, value_head=value_head, keys=keys,
                  config=cfg)
