"""The entropy bonus per action head (models.policy.HeadEntropyPPOLoss, algo.entropy_head_coeffs,
algo.entropy_normalized): checked against a hand computation over a small random batch."""

from __future__ import annotations

import math

import pytest
import torch

from envs.spaces import HEAD_INDEX, HEAD_NAMES, HEAD_OFFSETS, HEAD_SIZES, NUM_HEADS
from models.config import load_model_config
from models.fake_data import fake_batch
from models.heads import normalized_entropy
from models.policy import build_policy

torch.set_num_threads(1)
VALID = "valid"


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    policy = build_policy(load_model_config("small"))
    with torch.no_grad():  # heads far from uniform, so that every head's entropy differs
        policy.networks.heads.w2.normal_(std=1.0)
        policy.networks.heads.b2.normal_(std=2.0)
    return policy


def _batch(policy, steps: int = 24, seed: int = 0, one_fire_value: bool = False):
    """One step of ``steps`` lanes (two agents each) with sampled actions, advantages and a loss mask."""
    keys = policy.keys
    g = torch.Generator().manual_seed(seed)
    td = fake_batch(keys, (steps,), policy.config.lstm_size, generator=g)
    # Every step starts a match: the loss's recurrent mode (time = the last batch dim) restarts at each one
    # from the stored state, as the sampling pass did.
    td.set(keys.is_init, torch.ones(steps, 1, dtype=torch.bool))
    if one_fire_value:  # the env leaves the fire head a single legal value
        masks = td.get(keys.observation_part("head_masks"))
        o = HEAD_OFFSETS[HEAD_INDEX["fire"]]
        masks[..., o] = 1
        masks[..., o + 1:o + HEAD_SIZES[HEAD_INDEX["fire"]]] = 0
    with torch.no_grad():
        policy.actor(td)
    td.set(keys.agent("advantage"), torch.randn(steps, 2, 1, generator=g))
    td.set(keys.agent("value_target"), torch.randn(steps, 2, 1, generator=g))
    valid = torch.ones(steps, dtype=torch.bool)
    valid[-5:] = False  # padding
    td.set(VALID, valid)
    return td.exclude(keys.agent(keys.core), keys.agent(keys.features), keys.agent(keys.head_input))


def _loss(policy, **kwargs):
    loss = policy.ppo_loss(clip_epsilon=0.2, critic_coeff=0.5, **kwargs)
    loss.loss_mask_key = VALID
    return loss


def _by_hand(policy, td, coeffs: dict[str, float], normalized: bool) -> torch.Tensor:
    """-mean over the valid steps and agents of sum_h coeff_h * H_h."""
    with torch.no_grad():
        entropy, count = policy.actor.get_dist(td.clone(False)).head_entropy_and_legal_count()
    if normalized:
        entropy = torch.where(count > 1, entropy / torch.log(count.double()).clamp_min(1e-12).float(), 0.0)
    weights = torch.tensor([coeffs[name] for name in HEAD_NAMES])
    bonus = (entropy * weights).sum(-1)[td.get(VALID)]  # [valid steps, agents]
    return -bonus.mean()


@pytest.mark.parametrize("normalized", [False, True])
def test_per_head_coefficients_weigh_each_heads_entropy_as_computed_by_hand(policy, normalized):
    td = _batch(policy)
    multipliers = {"fire": 3.0, "gun_yaw": 0.0, "lean": 0.5}
    coeffs = {name: 0.01 * multipliers.get(name, 1.0) for name in HEAD_NAMES}
    out = _loss(policy, entropy_coeff=0.01, entropy_head_coeffs=multipliers, entropy_normalized=normalized)(td)
    assert abs(float(out["kl_approx"])) < 1e-5  # the loss scores the batch as it was sampled
    expected = _by_hand(policy, td, coeffs, normalized)
    torch.testing.assert_close(out["loss_entropy"], expected, rtol=1e-5, atol=1e-7)
    # Other multipliers give another bonus: the coefficients do reach the loss.
    plain = _loss(policy, entropy_coeff=0.01, entropy_normalized=normalized)(td)
    torch.testing.assert_close(plain["loss_entropy"], _by_hand(policy, td, dict.fromkeys(HEAD_NAMES, 0.01), normalized),
                               rtol=1e-5, atol=1e-7)
    assert not torch.isclose(plain["loss_entropy"], out["loss_entropy"])
    # The logged entropy is the heads' entropies in nats over the valid steps, whatever the weighting.
    torch.testing.assert_close(out["entropy"], -_by_hand(policy, td, dict.fromkeys(HEAD_NAMES, 1.0), False),
                               rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(out["head_entropy"].sum(), out["entropy"])


def test_without_per_head_settings_the_bonus_is_cliplosss_on_the_summed_entropy(policy):
    td = _batch(policy, seed=1)
    out = _loss(policy, entropy_coeff=0.02)(td)
    with torch.no_grad():
        total = policy.actor.get_dist(td.clone(False)).entropy()[td.get(VALID)]
    torch.testing.assert_close(out["loss_entropy"], -0.02 * total.mean(), rtol=1e-5, atol=1e-7)


def test_a_head_with_one_legal_value_contributes_no_normalised_entropy(policy):
    td = _batch(policy, seed=2, one_fire_value=True)
    with torch.no_grad():
        dist = policy.actor.get_dist(td.clone(False))
        entropy, count = dist.head_entropy_and_legal_count()
        normalized = dist.head_entropy(normalized=True)
    fire = HEAD_INDEX["fire"]
    assert (count[..., fire] == 1).all()
    assert (normalized[..., fire] == 0).all() and torch.isfinite(normalized).all()
    assert (normalized[..., :fire] > 0).any() or (normalized[..., fire + 1:] > 0).any()
    # So fire's coefficient changes nothing, and the gradient stays finite (no 0/0 through log(1)).
    low = _loss(policy, entropy_head_coeffs={"fire": 1.0}, entropy_normalized=True)(td)
    high_loss = _loss(policy, entropy_head_coeffs={"fire": 100.0}, entropy_normalized=True)
    high = high_loss(td)
    torch.testing.assert_close(low["loss_entropy"], high["loss_entropy"])
    assert math.isnan(float(high["head_entropy_normalized"][fire]))  # fire never had a choice
    policy.networks.zero_grad()
    high["loss_entropy"].backward()
    assert all(torch.isfinite(p.grad).all() for p in policy.networks.parameters() if p.grad is not None)
    policy.networks.zero_grad()


def test_normalised_entropy_is_one_for_a_uniform_head_and_zero_for_a_single_value():
    count = torch.tensor([1, 2, 5, 21])
    uniform = torch.log(count.float())
    torch.testing.assert_close(normalized_entropy(uniform, count), torch.tensor([0.0, 1.0, 1.0, 1.0]))


def test_a_fresh_policy_has_normalised_head_entropies_near_one():
    torch.manual_seed(0)
    fresh = build_policy(load_model_config("small"))  # near-uniform heads at initialisation
    out = _loss(fresh, entropy_normalized=True)(_batch(fresh, seed=3))
    per_head = out["head_entropy_normalized"]
    assert per_head.shape == (NUM_HEADS,)
    assert ((per_head > 0.97) & (per_head <= 1.0 + 1e-5)).all(), per_head


def test_an_unknown_head_is_refused_by_the_loss(policy):
    with pytest.raises(ValueError, match="trigger"):
        policy.ppo_loss(entropy_head_coeffs={"trigger": 2.0})
