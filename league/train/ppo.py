"""Recurrent PPO over collected matches: GAE, the learner's sequences, the update.

A collected batch is ``[lanes, time]`` with two seats per step (see
``league.train.match_env``). :func:`learner_sequences` turns it into what
the loss trains on:

0. with ``algo.normalize_returns``, the rewards divided by a running standard
   deviation of the discounted return (:class:`ReturnNormalizer`, the learner's
   state), so that the critic's targets do not grow with the rewards' units.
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
whole sequences through ``ClipPPOLoss`` (``models.policy.HeadEntropyPPOLoss``:
an entropy bonus per head), advantages standardised per minibatch (or over the
batch, ``algo.advantage_norm``), with gradient clipping and a learning-rate
schedule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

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


def _reward(data: TensorDictBase, policy: Policy) -> torch.Tensor:
    """The batch's rewards per seat, ``[lanes, T, seats, 1]``."""
    return data.get(("next", *policy.keys.agent("reward")))


def gae_targets(data: TensorDictBase, policy: Policy, algo: AlgoConfig, reward: torch.Tensor | None = None):
    """Synchronous PPO: ``(advantage, value_target, value)`` ``[lanes, T, seats, 1]`` by GAE over the
    collected values (the acting policy is the learner's); ``reward``: in place of the batch's (scaled)."""
    k = policy.keys
    value = data.get(k.agent(k.value))
    next_value, done, end = _next_value_and_ends(data, policy, value)
    advantage, value_target = generalized_advantage_estimate(
        algo.gamma, algo.gae_lambda, value, next_value, _reward(data, policy) if reward is None else reward, done,
        end, time_dim=1)
    return advantage, value_target, value


@torch.no_grad()
def vtrace_targets(data: TensorDictBase, policy: Policy, algo: AlgoConfig, reward: torch.Tensor | None = None):
    """Asynchronous: ``(advantage, value_target, value)`` ``[lanes, T, seats, 1]`` by V-trace, with the
    learner's ``policy`` re-scoring the behaviour policy's actions and valuing every step; ``reward``: in
    place of the batch's (scaled)."""
    k = policy.keys
    td = data.select(*_step_keys(policy), k.is_init).to(_device(policy))
    with set_recurrent_mode(True):  # time is the batch's last dim; the LSTM starts from the stored state
        log_pi = policy.actor.get_dist(td).log_prob(td.get(k.agent(k.action))).unsqueeze(-1).to(data.device)
        value = policy.value_head(td).get(k.agent(k.value)).to(data.device)
    next_value, done, end = _next_value_and_ends(data, policy, value)
    advantage, value_target = vtrace(algo, log_pi, data.get(k.agent(k.log_prob)).unsqueeze(-1), value, next_value,
                                     _reward(data, policy) if reward is None else reward, done, end)
    return advantage, value_target, value


def vtrace(algo: AlgoConfig, log_pi: torch.Tensor, log_mu: torch.Tensor, value: torch.Tensor,
           next_value: torch.Tensor, reward: torch.Tensor, done: torch.Tensor, terminated: torch.Tensor):
    """V-trace's policy-gradient advantage and value target, every input ``[lanes, T, seats, 1]``.

    With ``rho_t = min(rho_clip, pi/mu)``, ``c_t = lambda min(c_clip, pi/mu)`` and
    ``delta_t = rho_t (r_t + gamma V(s_t+1) - V(s_t))``: ``vs_t = V(s_t) + delta_t
    + gamma c_t (vs_t+1 - V(s_t+1))`` and the advantage ``rho_t (r_t + gamma vs_t+1 - V(s_t))``;
    nothing flows back across a ``done``. ``lambda`` is ``algo.vtrace_lambda`` (the IMPALA paper's
    remark on trading variance for bias; 1 is its plain V-trace).
    """
    c_thresh = algo.vtrace_c_clip
    if algo.vtrace_lambda < 1.0:
        # TorchRL's estimator takes min(pi/mu, c_thresh) per step; lambda * min(c_clip, pi/mu) never exceeds
        # pi/mu, so handing it that as the threshold gives exactly the lambda-weighted trace
        c_thresh = algo.vtrace_lambda * (log_pi - log_mu).exp().clamp_max(algo.vtrace_c_clip)
    return vtrace_advantage_estimate(algo.gamma, log_pi, log_mu, value, next_value, reward, done, terminated,
                                     rho_thresh=algo.vtrace_rho_clip, c_thresh=c_thresh, time_dim=1)


class ReturnNormalizer:
    """Rewards over a running standard deviation of the discounted return, as Gymnasium's
    ``NormalizeReward`` and SB3's ``VecNormalize`` scale them, so that the critic's targets do not grow with
    the rewards' units (a match ends with +-25).

    Per lane and seat a discounted return runs on, ``G = gamma * G + r``, restarting after each match end;
    the mean and variance of ``G`` over the learner's steps (``("player", "learner")``) are kept (Chan's
    parallel update, from Gymnasium's start: mean 0, variance 1, count 1e-4), and every reward of the batch,
    the opponent seats' too (cheaper than picking, and they never reach the loss), is divided by
    ``sqrt(var + epsilon)``. Not centred: shifting rewards would change what is optimal; scaling does not.

    No clip by default (SB3 clips at 10): a match-end reward is many stds of ``G`` (the caveat below; about 12
    for +-25 over 160 steps), and a clip would cut wins and losses but not the shaping terms, and so change
    the task. ``clip`` sets one.

    A match goes on across batches, so the ``G`` of each lane and seat still playing at a batch's end is
    kept for the batch that continues it, keyed by the lane and the collector's trajectory id
    (``("collector", "traj_ids")``, unique across a collector's workers; by the lane alone without it): in
    async mode batches of several workers come in turns, and each finds its own. (Each Ray actor numbers
    its trajectories from 0, so there two matches may share a key and swap their running returns: a
    small error in the statistics only.) Only ``mean``, ``var`` and ``count`` are learner state
    (:meth:`state_dict`): a resumed run starts new matches.

    The caveat of this estimate: ``G`` runs forward from a match's start, so a match-end reward enters it
    at one step only, and its std is about that reward over sqrt(match length). The value targets, which
    see that reward at every step before it (discounted), keep a std of several units after scaling:
    on -0.05 +- 0.03 per step and +-25 at the end, 16 -> 6 for matches of 100-300 steps, 6 -> 3 for
    600-3000 (docs/training.md).
    """

    def __init__(self, gamma: float, clip: float | None = None, epsilon: float = 1e-8, keep: int = 4096):
        self.gamma, self.clip, self.epsilon, self.keep = gamma, clip, epsilon, keep
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4
        self.open: dict[tuple[int, int], torch.Tensor] = {}  # (lane, trajectory) -> G per seat, float64

    @property
    def std(self) -> float:
        """What rewards are divided by."""
        return math.sqrt(self.var + self.epsilon)

    def __call__(self, reward: torch.Tensor, done: torch.Tensor, learner: torch.Tensor,
                 trajectory: torch.Tensor | None = None) -> torch.Tensor:
        """``reward`` ``[lanes, T, seats, 1]`` scaled, after learning from this batch's returns.

        ``done`` ``[lanes, T(, 1)]``: the match ended at that step; ``learner`` like ``reward``: the seats
        whose returns count; ``trajectory`` ``[lanes, T]``: the collector's trajectory ids, or None."""
        discounted = self.discounted_returns(reward[..., 0], done.reshape(done.shape[:2]), trajectory)
        self.update(discounted[learner[..., 0].bool()])
        scaled = reward / self.std
        return scaled if self.clip is None else scaled.clamp(-self.clip, self.clip)

    def discounted_returns(self, reward: torch.Tensor, done: torch.Tensor,
                           trajectory: torch.Tensor | None = None) -> torch.Tensor:
        """The running discounted return after each step, ``[lanes, T, seats]`` (float64), from ``reward``
        ``[lanes, T, seats]``; picks up the returns of matches that went on from an earlier batch, and keeps
        those that go on after this one."""
        lanes, steps, seats = reward.shape

        def key(lane: int, t: int) -> tuple[int, int]:
            return lane, -1 if trajectory is None else int(trajectory[lane, t])

        g = torch.zeros(lanes, seats, dtype=torch.float64)
        for lane in range(lanes):
            carried = self.open.pop(key(lane, 0), None)
            if carried is not None and carried.shape == (seats,):
                g[lane] = carried
        out = torch.empty(lanes, steps, seats, dtype=torch.float64)
        reward, ended = reward.double(), done.bool().unsqueeze(-1)
        for t in range(steps):
            g = reward[:, t] + self.gamma * g
            out[:, t] = g
            g = torch.where(ended[:, t], 0.0, g)
        for lane in range(lanes):
            if not ended[lane, -1, 0]:
                self.open[key(lane, steps - 1)] = g[lane].clone()
        while len(self.open) > self.keep:  # matches whose next batch never came (a worker gone)
            self.open.pop(next(iter(self.open)))
        return out

    def update(self, returns: torch.Tensor) -> None:
        """Merge the mean and variance of ``returns`` (any shape) into the running ones."""
        n = returns.numel()
        if n == 0:
            return
        mean, var = float(returns.mean()), float(returns.var(unbiased=False))
        total = self.count + n
        delta = mean - self.mean
        self.var = (self.var * self.count + var * n + delta * delta * self.count * n / total) / total
        self.mean += delta * n / total
        self.count = total

    def state_dict(self) -> dict:
        return {"mean": self.mean, "var": self.var, "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.mean, self.var, self.count = float(state["mean"]), float(state["var"]), float(state["count"])
        self.open.clear()


def standardize(advantage: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """``(advantage - mean) / (std + 1e-8)``, mean and std over the ``valid`` entries (all by default);
    every entry is shifted and scaled, padding too, so that it stays finite."""
    if valid is None:
        valid = torch.ones_like(advantage, dtype=torch.bool)
    while valid.ndim < advantage.ndim:
        valid = valid.unsqueeze(-1)
    weight = valid.expand_as(advantage).to(advantage.dtype)
    n = weight.sum()
    mean = (advantage * weight).sum() / n.clamp_min(1)
    std = (((advantage - mean) ** 2 * weight).sum() / (n - 1).clamp_min(1)).sqrt()
    return (advantage - mean) / (std + 1e-8)


def learner_sequences(data: TensorDictBase, policy: Policy, algo: AlgoConfig,
                      returns: ReturnNormalizer | None = None) -> TensorDict:
    """The learner's steps of a collected batch as padded sequences ``[n, sequence_length]`` (module doc).

    ``policy``: in sync mode the acting policy (whose values the batch holds), in async mode the
    learner's (V-trace re-scores the batch with it). ``returns``: the learner's return normaliser
    (``PPOLearner.returns``); it scales the rewards and learns from this batch; None: the raw rewards."""
    k = policy.keys
    lanes, steps = data.batch_size
    seats = data.get(("player", "learner")).shape[2]
    reward = _reward(data, policy)
    if returns is not None:
        reward = returns(reward, data.get(("next", "done")), data.get(("player", "learner")),
                         data.get(("collector", "traj_ids"), None))
    targets = vtrace_targets if algo.mode == "async" else gae_targets
    advantage, value_target, value = targets(data, policy, algo, reward)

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
    if algo.advantage_norm == "batch":  # "minibatch": PPOLearner.update, per minibatch
        kept.set(k.agent("advantage"), standardize(kept.get(k.agent("advantage"))))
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
    entropy: float  # sum of the heads' entropies in nats (the joint entropy by the chain rule)
    kl_approx: float
    clip_fraction: float
    grad_norm: float
    explained_variance: float
    head_entropy: dict[str, float]  # each head's entropy in nats, given the heads before it
    learning_rate: float
    samples: int  # learner steps trained on
    # each head's entropy over log(its legal values), where it had a choice (1: uniform, 0: deterministic)
    head_entropy_normalized: dict[str, float] = field(default_factory=dict)
    return_std: float = math.nan  # what rewards were divided by (algo.normalize_returns), after this batch


class PPOLearner:
    """``HeadEntropyPPOLoss`` (a ``ClipPPOLoss``) + Adam over a policy's networks, and the return normaliser."""

    def __init__(self, policy: Policy, algo: AlgoConfig, generator: torch.Generator):
        self.policy = policy
        self.algo = algo
        self.generator = generator
        # Advantages are standardised in update() or learner_sequences (algo.advantage_norm), not by ClipPPOLoss's
        # normalize_advantage: TorchRL 0.15 masks that only with "shifted_valid", not loss_mask_key (the padding).
        self.loss = policy.ppo_loss(shared_trunk=algo.shared_trunk, clip_epsilon=algo.clip_epsilon,
                                    entropy_coeff=algo.entropy_coeff, entropy_head_coeffs=algo.entropy_head_coeffs,
                                    entropy_normalized=algo.entropy_normalized, critic_coeff=algo.critic_coeff,
                                    loss_critic_type=algo.loss_critic_type, normalize_advantage=False)
        self.loss.loss_mask_key = VALID
        self.optimizer = torch.optim.Adam(policy.networks.parameters(), lr=algo.lr, eps=algo.adam_eps)
        # learner_sequences(..., returns=learner.returns) scales the rewards and updates it
        self.returns = ReturnNormalizer(algo.gamma) if algo.normalize_returns else None

    def update(self, sequences: TensorDict, progress: float) -> UpdateStats:
        algo = self.algo
        k = self.policy.keys
        lr = learning_rate(algo, progress)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        device = next(self.policy.networks.parameters()).device
        sequences = sequences.to(device)
        per_minibatch = algo.minibatch_size // algo.sequence_length
        count = sequences.shape[0]
        sums: dict[str, float] = {}
        heads, heads_normalized = [], []
        minibatches = 0
        with set_recurrent_mode(True):
            for _ in range(algo.epochs):
                order = torch.randperm(count, generator=self.generator).to(device)
                for start in range(0, count, per_minibatch):
                    minibatch = sequences[order[start:start + per_minibatch]]  # a copy: sequences stay as they are
                    if algo.advantage_norm == "minibatch":
                        minibatch.set(k.agent("advantage"),
                                      standardize(minibatch.get(k.agent("advantage")), minibatch.get(VALID)))
                    out = self.loss(minibatch)
                    total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                    self.optimizer.zero_grad(set_to_none=True)
                    total.backward()
                    grad_norm = torch.nn.utils.clip_grad_norm_(self.policy.networks.parameters(), algo.max_grad_norm)
                    self.optimizer.step()
                    for name in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx",
                                 "clip_fraction"):
                        sums[name] = sums.get(name, 0.0) + float(out[name].detach())
                    sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad_norm)
                    heads.append(out["head_entropy"].detach())
                    heads_normalized.append(out["head_entropy_normalized"].detach())
                    minibatches += 1
        means = {name: value / minibatches for name, value in sums.items()}
        # Entropies as the loss saw them, over every minibatch's valid steps (before each step).
        head_entropy = torch.stack(heads).mean(0).tolist()
        head_entropy_normalized = torch.stack(heads_normalized).nanmean(0).tolist()
        return UpdateStats(**means, explained_variance=explained_variance(sequences, self.policy),
                           head_entropy=dict(zip(HEAD_NAMES, head_entropy)), learning_rate=lr,
                           samples=int(sequences.get(VALID).sum()),
                           head_entropy_normalized=dict(zip(HEAD_NAMES, head_entropy_normalized)),
                           return_std=self.returns.std if self.returns is not None else math.nan)

    def state_dict(self) -> dict:
        state = {"optimizer": self.optimizer.state_dict(), "generator": self.generator.get_state()}
        if self.returns is not None:
            state["returns"] = self.returns.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        if self.returns is not None and "returns" in state:  # a checkpoint from before: fresh statistics
            self.returns.load_state_dict(state["returns"])
