"""Recurrent PPO over collected matches: GAE, the learner's sequences, the update.

A collected batch is ``[lanes, time]`` with two seats per step (see
``league.train.match_env``). :func:`learner_sequences` turns it into what
the loss trains on:

1. values and advantages, per seat along time. Synchronous PPO (``algo.mode
   = sync``): GAE over the values the acting policy wrote, which are the
   learner's own; only the last step of each lane needs the value of its
   next observation (one pass). Asynchronous (``async``, IMPALA-style): the
   batch was acted by an older policy, so one pass of the learner's policy
   gives its log-probs of the actions taken and its values, and V-trace
   (TorchRL's ``vtrace_advantage_estimate``, importance weights clipped at
   ``vtrace_rho_clip`` and ``vtrace_c_clip``) corrects the gap; the clipped
   PPO ratio then runs against the behaviour log-probs.
2. seat-major rows: each (lane, seat) becomes one row ``[lanes * 2, time]``
   with a single-agent group dim, so seats are trained apart.
3. the learner's steps only: in each row the steps where the seat was the
   learner are kept, in order (seat 0 always, seat 1 in mirror matches). The
   steps dropped are whole matches of an opponent, and a match begins with
   ``is_init``; so the kept steps of a row are whole episodes, except at the
   row's start, where the batch cut a match that goes on: there ``is_init``
   is set, so that the LSTM restarts from the state stored at collection.
4. sequences: the kept steps of all rows, end to end, cut into sequences of
   ``sequence_length``; the last one is padded and its padding masked out
   (``"valid"``). In recurrent mode the LSTM starts each sequence from its
   stored state and restarts wherever ``is_init`` is set.

:class:`PPOLearner` then runs ``epochs`` passes of shuffled minibatches of
whole sequences through ``ClipPPOLoss``, with gradient clipping and a
learning-rate schedule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.modules import set_recurrent_mode
from torchrl.objectives.value.functional import generalized_advantage_estimate, vtrace_advantage_estimate

from envs.spaces import HEAD_NAMES
from league.train.config import AlgoConfig
from models.policy import ENCODED_PARTS, MASKS_PART, Policy

VALID = "valid"  # root key of the sequences: False on padding


def _step_keys(policy: Policy) -> list:
    """Per-seat entries a training step needs from the collected batch."""
    k = policy.keys
    return ([k.observation_part(p) for p in (*ENCODED_PARTS, MASKS_PART)]
            + [k.agent(n) for n in (k.hidden, k.cell, k.action, k.log_prob, k.value)])


@torch.no_grad()
def bootstrap_values(data: TensorDictBase, policy: Policy) -> torch.Tensor:
    """The value of the observation after each lane's last step, ``[lanes, seats, 1]``, on ``data``'s device."""
    k = policy.keys
    last = data.get("next")[:, -1]
    td = last.select(*[k.observation_part(p) for p in ENCODED_PARTS], k.agent(k.hidden), k.agent(k.cell))
    td.set(k.is_init, torch.zeros(*last.batch_size, 1, dtype=torch.bool))
    return policy.value(td.to(_device(policy))).get(k.agent(k.value)).to(data.device)


def _device(policy: Policy) -> torch.device:
    return next(policy.networks.parameters()).device


def _next_value_and_ends(data: TensorDictBase, policy: Policy, value: torch.Tensor):
    """Each step's next value (the next step's, the bootstrap value after a lane's last) and its
    ``done`` and ``terminated`` flags per seat, all like ``value``."""
    next_value = torch.cat([value[:, 1:], bootstrap_values(data, policy).unsqueeze(1)], dim=1)
    end = data.get(("next", "terminated")).unsqueeze(2).expand_as(value)
    done = data.get(("next", "done")).unsqueeze(2).expand_as(value)
    return next_value, done, end


def gae_targets(data: TensorDictBase, policy: Policy, algo: AlgoConfig):
    """Synchronous PPO: ``(advantage, value_target, value)`` ``[lanes, T, seats, 1]`` by GAE over the
    collected values (the acting policy is the learner's)."""
    k = policy.keys
    value = data.get(k.agent(k.value))
    next_value, done, end = _next_value_and_ends(data, policy, value)
    advantage, value_target = generalized_advantage_estimate(
        algo.gamma, algo.gae_lambda, value, next_value, data.get(("next", *k.agent("reward"))), done, end,
        time_dim=1)
    return advantage, value_target, value


@torch.no_grad()
def vtrace_targets(data: TensorDictBase, policy: Policy, algo: AlgoConfig):
    """Asynchronous: ``(advantage, value_target, value)`` ``[lanes, T, seats, 1]`` by V-trace, with the
    learner's ``policy`` re-scoring the behaviour policy's actions and valuing every step."""
    k = policy.keys
    td = data.select(*_step_keys(policy), k.is_init).to(_device(policy))
    with set_recurrent_mode(True):  # time is the batch's last dim; the LSTM starts from the stored state
        log_pi = policy.actor.get_dist(td).log_prob(td.get(k.agent(k.action))).unsqueeze(-1).to(data.device)
        value = policy.value_head(td).get(k.agent(k.value)).to(data.device)
    next_value, done, end = _next_value_and_ends(data, policy, value)
    advantage, value_target = vtrace(algo, log_pi, data.get(k.agent(k.log_prob)).unsqueeze(-1), value, next_value,
                                     data.get(("next", *k.agent("reward"))), done, end)
    return advantage, value_target, value


def vtrace(algo: AlgoConfig, log_pi: torch.Tensor, log_mu: torch.Tensor, value: torch.Tensor,
           next_value: torch.Tensor, reward: torch.Tensor, done: torch.Tensor, terminated: torch.Tensor):
    """V-trace's policy-gradient advantage and value target, every input ``[lanes, T, seats, 1]``.

    With ``rho_t = min(rho_clip, pi/mu)``, ``c_t = min(c_clip, pi/mu)`` and
    ``delta_t = rho_t (r_t + gamma V(s_t+1) - V(s_t))``: ``vs_t = V(s_t) + delta_t
    + gamma c_t (vs_t+1 - V(s_t+1))`` and the advantage ``rho_t (r_t + gamma vs_t+1 - V(s_t))``;
    nothing flows back across a ``done``.
    """
    return vtrace_advantage_estimate(algo.gamma, log_pi, log_mu, value, next_value, reward, done, terminated,
                                     rho_thresh=algo.vtrace_rho_clip, c_thresh=algo.vtrace_c_clip, time_dim=1)


def learner_sequences(data: TensorDictBase, policy: Policy, algo: AlgoConfig) -> TensorDict:
    """The learner's steps of a collected batch as padded sequences ``[n, sequence_length]`` (module doc).

    ``policy``: in sync mode the acting policy (whose values the batch holds), in async mode the
    learner's (V-trace re-scores the batch with it)."""
    k = policy.keys
    lanes, steps = data.batch_size
    seats = data.get(("player", "learner")).shape[2]
    targets = vtrace_targets if algo.mode == "async" else gae_targets
    advantage, value_target, value = targets(data, policy, algo)

    def seat_major(x: torch.Tensor) -> torch.Tensor:  # [lanes, T, seats, ...] -> [lanes * seats * T, 1, ...]
        return x.transpose(1, 2).reshape(lanes * seats * steps, 1, *x.shape[3:])

    flat = TensorDict({key: seat_major(data.get(key)) for key in _step_keys(policy)},
                      batch_size=[lanes * seats * steps])
    flat.set(k.agent(k.value), seat_major(value))  # async: the learner's values, for explained variance
    flat.set(k.agent("advantage"), seat_major(advantage))
    flat.set(k.agent("value_target"), seat_major(value_target))
    flat.set(k.is_init, data.get(k.is_init).unsqueeze(1).expand(lanes, seats, steps, 1).reshape(-1, 1))
    keep = data.get(("player", "learner")).squeeze(-1).transpose(1, 2).reshape(-1)
    kept = flat[keep]
    # The first kept step of each row restarts the LSTM from its stored state.
    row = torch.arange(lanes * seats).repeat_interleave(steps)[keep]
    row_start = torch.ones_like(row, dtype=torch.bool)
    row_start[1:] = row[1:] != row[:-1]
    kept.set(k.is_init, kept.get(k.is_init) | row_start.unsqueeze(-1))
    if algo.normalize_advantage:
        adv = kept.get(k.agent("advantage"))
        kept.set(k.agent("advantage"), (adv - adv.mean()) / (adv.std() + 1e-8))
    n = kept.shape[0]
    length = algo.sequence_length
    padded = math.ceil(n / length) * length
    # Padding repeats the last step (finite values) and is masked out of the loss.
    kept = kept[torch.cat([torch.arange(n), torch.full((padded - n,), n - 1)])]
    kept.set(VALID, torch.arange(padded) < n)
    return kept.reshape(padded // length, length)


def learning_rate(algo: AlgoConfig, progress: float) -> float:
    """The schedule's learning rate at ``progress`` (0 at the start, 1 at total_frames)."""
    progress = min(max(progress, 0.0), 1.0)
    if algo.lr_schedule == "constant":
        return algo.lr
    if algo.lr_schedule == "linear":
        return algo.lr + (algo.lr_final - algo.lr) * progress
    return algo.lr_final + 0.5 * (algo.lr - algo.lr_final) * (1.0 + math.cos(math.pi * progress))


def explained_variance(sequences: TensorDictBase, policy: Policy) -> float:
    """1 - Var(target - value) / Var(target) over the batch's learner steps, values as collected."""
    k = policy.keys
    valid = sequences.get(VALID)
    target = sequences.get(k.agent("value_target"))[valid]
    value = sequences.get(k.agent(k.value))[valid]
    var = target.var()
    return float(1.0 - (target - value).var() / var) if var > 0 else float("nan")


@dataclass
class UpdateStats:
    """Means over an update's minibatches."""

    loss_objective: float
    loss_critic: float
    loss_entropy: float
    entropy: float
    kl_approx: float
    clip_fraction: float
    grad_norm: float
    explained_variance: float
    head_entropy: dict[str, float]
    learning_rate: float
    samples: int  # learner steps trained on


class PPOLearner:
    """``ClipPPOLoss`` + Adam over a policy's networks."""

    def __init__(self, policy: Policy, algo: AlgoConfig, generator: torch.Generator):
        self.policy = policy
        self.algo = algo
        self.generator = generator
        self.loss = policy.ppo_loss(shared_trunk=algo.shared_trunk, clip_epsilon=algo.clip_epsilon,
                                    entropy_coeff=algo.entropy_coeff, critic_coeff=algo.critic_coeff,
                                    loss_critic_type=algo.loss_critic_type, normalize_advantage=False)
        self.loss.loss_mask_key = VALID
        self.optimizer = torch.optim.Adam(policy.networks.parameters(), lr=algo.lr, eps=algo.adam_eps)

    def update(self, sequences: TensorDict, progress: float) -> UpdateStats:
        algo = self.algo
        lr = learning_rate(algo, progress)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        device = next(self.policy.networks.parameters()).device
        sequences = sequences.to(device)
        per_minibatch = algo.minibatch_size // algo.sequence_length
        count = sequences.shape[0]
        sums: dict[str, float] = {}
        minibatches = 0
        with set_recurrent_mode(True):
            for _ in range(algo.epochs):
                order = torch.randperm(count, generator=self.generator).to(device)
                for start in range(0, count, per_minibatch):
                    out = self.loss(sequences[order[start:start + per_minibatch]])
                    total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                    self.optimizer.zero_grad(set_to_none=True)
                    total.backward()
                    grad_norm = torch.nn.utils.clip_grad_norm_(self.policy.networks.parameters(), algo.max_grad_norm)
                    self.optimizer.step()
                    for name in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx",
                                 "clip_fraction"):
                        sums[name] = sums.get(name, 0.0) + float(out[name].detach())
                    sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad_norm)
                    minibatches += 1
            head_entropy = self._head_entropy(sequences[:per_minibatch])
        means = {name: value / minibatches for name, value in sums.items()}
        return UpdateStats(**means, explained_variance=explained_variance(sequences, self.policy),
                           head_entropy=head_entropy, learning_rate=lr,
                           samples=int(sequences.get(VALID).sum()))

    @torch.no_grad()
    def _head_entropy(self, minibatch: TensorDict) -> dict[str, float]:
        """Entropy of each head (given the heads before it) over a minibatch's valid steps, after the update."""
        dist = self.policy.actor.get_dist(minibatch.clone(False))
        per_head = dist.head_entropy()[minibatch.get(VALID)]
        return {name: float(value) for name, value in zip(HEAD_NAMES, per_head.reshape(-1, len(HEAD_NAMES)).mean(0))}

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
