"""The nine action heads, produced in sequence with hierarchical masks, and
their distribution.

Head order is ``envs.spaces.HEAD_NAMES`` (fire, gun_yaw, gun_pitch, move_type,
path_type, motion, posture, lean, special), the order of the action vector.
Head ``h`` sees the policy torso's features plus the sum of the embeddings of
the values chosen by heads ``0..h-1`` (auto-regressive embedding, one
embedding row per head value in the flat ``head_masks`` layout). Its legal
values are the env's mask for that head AND the rule table of
``models/rules.py`` over the values already chosen, with the fallback
documented there.

:class:`AutoregressiveMaskedHeads` is a ``torch.distributions.Distribution``
over the whole 9-value action that ``ProbabilisticActor`` builds and
``ClipPPOLoss`` scores:

* ``sample`` / ``sample_and_log_prob`` run head by head;
* ``log_prob(action)`` is one teacher-forced pass (all heads at once, the
  embeddings of the given values) and is the sum of the heads' log-probs;
* ``entropy()`` is the sum over heads of each head's entropy given the values
  before it, along the stored ``action`` when the distribution was built with
  one (as in the loss), else along a fresh sample: a one-sample estimate of
  the joint entropy by the chain rule; ``head_entropy()`` gives each head's,
  ``head_entropy(normalized=True)`` each divided by log(its legal values at
  that step) (0 where one value is legal), on a 0..1 scale for every head;
* ``mode`` / ``deterministic_sample``: greedy decoding, each head's most
  likely legal value given the greedy values before it.
"""

from __future__ import annotations

import math

import torch
from torch import distributions as D
from torch import nn

from envs.spaces import HEAD_OFFSETS, HEAD_SIZES, MASK_SIZE, NUM_HEADS
from models.rules import forbid_matrix

MAX_HEAD = max(HEAD_SIZES)


def _masked_log_softmax(logits: torch.Tensor, legal: torch.Tensor) -> torch.Tensor:
    return torch.log_softmax(logits.masked_fill(~legal, torch.finfo(logits.dtype).min), dim=-1)


def normalized_entropy(entropy: torch.Tensor, legal_count: torch.Tensor) -> torch.Tensor:
    """``entropy / log(legal_count)``, 0 where at most one value is legal (its entropy is 0 anyway)."""
    # The divisor is never log(1) = 0, even where it is not selected: 0/0 would make the gradient NaN.
    return torch.where(legal_count > 1, entropy / torch.log(legal_count.clamp_min(2).to(entropy.dtype)), 0.0)


def _or_fallback(legal: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """``legal``, or ``fallback`` where ``legal`` leaves nothing (logical ops: ONNX has no bool Where).

    Rules give way to the env mask, ``_or_fallback(env & allowed, _or_fallback(env, valid))``, and an
    empty env mask to every valid value."""
    return legal | (fallback & ~legal.any(-1, keepdim=True))


class AutoregressiveHeads(nn.Module):
    """Parameters of the nine heads; ``forward`` is the policy torso over the core features."""

    def __init__(self, core_size: int, width: int, hidden: int, action_rules: bool = True):
        super().__init__()
        self.torso = nn.Sequential(nn.Linear(core_size, width), nn.ReLU())
        self.embedding = nn.Embedding(MASK_SIZE, width)
        # The heads' layers, packed as [head, in, out] so teacher forcing runs
        # all heads in one batched matmul; head h uses out columns [:HEAD_SIZES[h]].
        self.w1 = nn.Parameter(torch.empty(NUM_HEADS, width, hidden))
        self.b1 = nn.Parameter(torch.zeros(NUM_HEADS, hidden))
        self.w2 = nn.Parameter(torch.empty(NUM_HEADS, hidden, MAX_HEAD))
        self.b2 = nn.Parameter(torch.zeros(NUM_HEADS, MAX_HEAD))
        nn.init.normal_(self.embedding.weight, std=1.0 / math.sqrt(width))
        nn.init.normal_(self.w1, std=math.sqrt(2.0 / width))
        # A small output layer: the first policy is near uniform over legal values.
        nn.init.normal_(self.w2, std=0.01 / math.sqrt(hidden))

        # Layout tables, not state: never saved in a snapshot.
        self.register_buffer("offsets", torch.tensor(HEAD_OFFSETS), persistent=False)
        pad_index = torch.full((NUM_HEADS, MAX_HEAD), MASK_SIZE)  # MASK_SIZE: an always-False column
        for h, (o, n) in enumerate(zip(HEAD_OFFSETS, HEAD_SIZES)):
            pad_index[h, :n] = torch.arange(o, o + n)
        self.register_buffer("pad_index", pad_index, persistent=False)
        self.register_buffer("valid", pad_index < MASK_SIZE, persistent=False)
        forbid = torch.from_numpy(forbid_matrix()) if action_rules else torch.zeros(MASK_SIZE, MASK_SIZE, dtype=torch.bool)
        self.register_buffer("forbid", forbid, persistent=False)
        self.register_buffer("allow", ~forbid, persistent=False)  # decode's row per chosen value

    def forward(self, core: torch.Tensor) -> torch.Tensor:
        return self.torso(core)

    def all_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Padded logits ``[*, NUM_HEADS, MAX_HEAD]`` of every head from inputs ``[*, NUM_HEADS, width]``."""
        lead = x.shape[:-2]
        x = x.reshape(-1, NUM_HEADS, x.shape[-1]).transpose(0, 1)
        hidden = torch.relu(torch.baddbmm(self.b1.unsqueeze(1), x, self.w1))
        logits = torch.baddbmm(self.b2.unsqueeze(1), hidden, self.w2)
        return logits.transpose(0, 1).reshape(*lead, NUM_HEADS, MAX_HEAD)

    def _pad(self, flat: torch.Tensor) -> torch.Tensor:
        """A flat ``[*, MASK_SIZE]`` bool vector as ``[*, NUM_HEADS, MAX_HEAD]``, padding False."""
        return torch.cat([flat, flat.new_zeros(*flat.shape[:-1], 1)], dim=-1)[..., self.pad_index]

    def teacher_forced(self, features: torch.Tensor, env_masks: torch.Tensor, action: torch.Tensor):
        """Per-head log-probs ``[*, NUM_HEADS, MAX_HEAD]`` and legal masks given the whole action, in one pass."""
        flat = action + self.offsets
        emb = self.embedding(flat)
        before = torch.cat([torch.zeros_like(emb[..., :1, :]), emb[..., :-1, :].cumsum(-2)], dim=-2)
        logits = self.all_logits(features.unsqueeze(-2) + before)
        env = self._pad(env_masks)
        legal = _or_fallback(env & ~self._pad(self.forbid[flat].any(-2)), _or_fallback(env, self.valid))
        return _masked_log_softmax(logits, legal), legal

    def decode(self, features: torch.Tensor, env_masks: torch.Tensor, noise: torch.Tensor | None = None):
        """Choose the heads one by one: the action ``[*, NUM_HEADS]`` and its per-head log-probs.

        Head ``h`` takes ``argmax(log_prob_h + noise[..., h, :size_h])`` over its legal values: Gumbel-max,
        so standard Gumbel ``noise`` (:func:`gumbel_noise`) samples from the policy and ``None`` (or zeros)
        decodes greedily. A masked value is never taken, however large the noise. The same code is the
        exported policy's (``models/export.py``): plain operators that trace to ONNX, and as few of them as
        the chain allows, since a collector step runs it once per head on a small batch, where each
        operator's fixed cost is most of the time.
        """
        lead = features.shape[:-1]
        x = features.reshape(-1, features.shape[-1])
        env = self._pad(env_masks.reshape(-1, MASK_SIZE))  # [N, NUM_HEADS, MAX_HEAD]
        env_or_all = _or_fallback(env, self.valid)  # a head whose env mask is empty may take every value
        allowed = torch.ones_like(env_masks.reshape(-1, MASK_SIZE))  # no value chosen yet forbids anything
        if noise is not None:
            noise = noise.reshape(-1, NUM_HEADS, MAX_HEAD)
        floor = torch.finfo(x.dtype).min
        values, log_probs = [], []
        for h, (o, n) in enumerate(zip(HEAD_OFFSETS, HEAD_SIZES)):
            # the rules give way where they leave nothing, then the env mask where it is empty
            legal = _or_fallback(env[:, h, :n] & allowed[:, o:o + n], env_or_all[:, h, :n])
            hidden = torch.relu(torch.addmm(self.b1[h], x, self.w1[h]))
            logits = torch.addmm(self.b2[h, :n], hidden, self.w2[h, :, :n])
            logp = torch.log_softmax(torch.where(legal, logits, floor), dim=-1)
            score = logp if noise is None else torch.where(legal, logp + noise[:, h, :n], floor)
            value = score.argmax(-1, keepdim=True)
            values.append(value)
            log_probs.append(logp.gather(-1, value))
            if h + 1 < NUM_HEADS:
                flat = value.squeeze(-1) + o
                x = x + self.embedding.weight[flat]
                allowed = allowed & self.allow[flat]
        return (torch.cat(values, -1).reshape(*lead, NUM_HEADS),
                torch.cat(log_probs, -1).reshape(*lead, NUM_HEADS))


def gumbel_noise(shape: torch.Size | tuple[int, ...], generator: torch.Generator | None = None) -> torch.Tensor:
    """Standard Gumbel samples ``[*shape, NUM_HEADS, MAX_HEAD]`` for :meth:`AutoregressiveHeads.decode`.

    ``-log(-log(u))`` with ``u`` kept off 0, so every sample is finite (from about -3.8 to 16.6)."""
    u = torch.rand(*shape, NUM_HEADS, MAX_HEAD, generator=generator)
    return u.clamp_(min=1e-20).log_().neg_().log_().neg_()


class AutoregressiveMaskedHeads(D.Distribution):
    """The distribution of the whole action (see the module doc).

    ``features``: the torso's output ``[*batch, width]``; ``head_masks``: the
    env's flat 0/1 masks ``[*batch, MASK_SIZE]``; ``heads``: the
    :class:`AutoregressiveHeads` holding the parameters; ``action``: a stored
    action ``[*batch, NUM_HEADS]`` to teacher-force (absent while collecting).
    """

    arg_constraints: dict = {}
    has_rsample = False

    def __init__(
        self,
        features: torch.Tensor,
        head_masks: torch.Tensor,
        heads: AutoregressiveHeads,
        action: torch.Tensor | None = None,
    ):
        self.features = features
        self.env_masks = head_masks.bool()
        self.heads = heads
        self.action = action
        super().__init__(batch_shape=features.shape[:-1], event_shape=(NUM_HEADS,), validate_args=False)
        # Computed here, not lazily: a loss may swap the parameters in only
        # around the construction of the distribution.
        self._teacher = None if action is None else heads.teacher_forced(features, self.env_masks, action)

    def _expanded(self, sample_shape):
        shape = torch.Size(sample_shape) + self.batch_shape
        return self.features.expand(*shape, -1), self.env_masks.expand(*shape, -1)

    def _teacher_pass(self, value: torch.Tensor):
        if value is self.action:
            return self._teacher
        features, masks = self.features, self.env_masks
        if value.shape[:-1] != self.batch_shape:
            features, masks = self._expanded(value.shape[:-1 - len(self.batch_shape)])
        return self.heads.teacher_forced(features, masks, value)

    def sample_and_log_prob(self, sample_shape=torch.Size()):
        """A sampled action and its log-prob, from the sampling pass itself."""
        features, masks = self._expanded(sample_shape)
        value, log_probs = self.heads.decode(features, masks, gumbel_noise(features.shape[:-1]))
        return value, log_probs.sum(-1)

    def sample(self, sample_shape=torch.Size()) -> torch.Tensor:
        with torch.no_grad():
            return self.sample_and_log_prob(sample_shape)[0]

    @property
    def mode(self) -> torch.Tensor:
        with torch.no_grad():
            return self.heads.decode(self.features, self.env_masks)[0]

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.mode

    def legal_values(self, value: torch.Tensor) -> torch.Tensor:
        """The legal values ``[*, NUM_HEADS, MAX_HEAD]`` of each head given the earlier values of ``value``."""
        return self._teacher_pass(value)[1]

    def head_log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Each head's log-prob ``[*, NUM_HEADS]`` of ``value``, teacher-forced."""
        log_probs, _ = self._teacher_pass(value)
        return log_probs.gather(-1, value.unsqueeze(-1)).squeeze(-1)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        return self.head_log_prob(value).sum(-1)

    def head_entropy_and_legal_count(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Each head's entropy ``[*batch, NUM_HEADS]`` given the earlier values (stored action, or a sample),
        and how many values it could take there (the same shape)."""
        if self._teacher is None:
            log_probs, legal = self._teacher_pass(self.sample())
        else:
            log_probs, legal = self._teacher
        return -torch.where(legal, log_probs.exp() * log_probs, 0.0).sum(-1), legal.sum(-1)

    def head_entropy(self, normalized: bool = False) -> torch.Tensor:
        """Each head's entropy ``[*batch, NUM_HEADS]`` given the earlier values (stored action, or a sample);
        ``normalized``: over log(the head's legal values there), 0 where only one is legal."""
        entropy, legal_count = self.head_entropy_and_legal_count()
        return normalized_entropy(entropy, legal_count) if normalized else entropy

    def entropy(self) -> torch.Tensor:
        return self.head_entropy().sum(-1)
