"""The policy network (models/): config, rule table, masked auto-regressive
heads, circular lidar convolution, recurrent core, TorchRL plumbing, snapshots.

Everything runs the small preset (conf/model/small.yaml) on CPU."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import Compose, InitTracker, PettingZooWrapper, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import set_recurrent_mode
from torchrl.objectives.value import GAE

from envs import parallel_env
from envs.spaces import (
    DEPTH_SHAPE, HEAD_INDEX, HEAD_NAMES, HEAD_OFFSETS, HEAD_SIZES, HEADS, LIDAR_SHAPE, MASK_SIZE, NUM_HEADS,
)
from models.config import CONF_DIR, ModelConfig, load_model_config
from models.encoders import DepthEncoder, LidarEncoder
from models.fake_data import fake_batch, random_head_masks
from models.heads import AutoregressiveHeads, AutoregressiveMaskedHeads
from models.policy import PolicyKeys, build_policy
from models.rules import ACTION_RULES, ActionRule, forbid_matrix, rule_table_markdown
from models.snapshots import SnapshotError, load_policy_weights, save_policy_weights

torch.set_num_threads(1)
DOCS = Path(__file__).resolve().parent.parent / "docs" / "policy.md"


@pytest.fixture(scope="module")
def small() -> ModelConfig:
    return load_model_config("small")


def _policy(cfg: ModelConfig, seed: int = 0, keys: PolicyKeys | None = None):
    torch.manual_seed(seed)
    return build_policy(cfg, keys)


def _sharpen(heads: AutoregressiveHeads, scale: float = 3.0) -> None:
    """Make the heads' logits far from uniform, so that conditioning matters in the checks."""
    with torch.no_grad():
        heads.w2.normal_(std=scale / math.sqrt(heads.w2.shape[1]))
        heads.b2.normal_(std=scale)
        heads.embedding.weight.mul_(4.0)


# -- config ---------------------------------------------------------------


def test_every_model_yaml_mirrors_the_model_config_keys():
    names = {f.name for f in dataclasses.fields(ModelConfig)}
    for path in sorted(CONF_DIR.glob("*.yaml")):
        assert set(yaml.safe_load(path.read_text())) == names, path.name
        assert isinstance(load_model_config(path.stem), ModelConfig)


def test_unknown_model_config_key_is_an_error_naming_it():
    with pytest.raises(ValueError, match="lstm_sise"):
        ModelConfig.from_mapping({"lstm_sise": 64})


def test_lidar_layers_must_divide_the_ring():
    with pytest.raises(ValueError, match="lidar"):
        ModelConfig(lidar_channels=[4] * 5)


# -- rule table -----------------------------------------------------------


def test_rule_table_in_the_docs_is_the_one_in_the_code():
    assert rule_table_markdown() in DOCS.read_text()


def test_a_rule_can_only_look_back():
    with pytest.raises(ValueError, match="later head"):
        forbid_matrix((ActionRule("posture", ("prone",), "fire", ("fire",), "backwards"),))


def test_a_rule_naming_an_unknown_value_is_an_error():
    with pytest.raises(ValueError, match="sprnt"):
        forbid_matrix((ActionRule("fire", ("fire",), "move_type", ("sprnt",), "typo"),))


def _rule_forbidden(action: np.ndarray) -> list[set[int]]:
    """Independent oracle: per head, the values the rule table forbids given the action's earlier values."""
    forbidden = [set() for _ in HEAD_NAMES]
    for rule in ACTION_RULES:
        when = HEAD_INDEX[rule.when]
        if HEADS[when].values[action[when]] in rule.values:
            target = HEAD_INDEX[rule.forbid]
            forbidden[target] |= {HEADS[target].values.index(v) for v in rule.forbidden}
    return forbidden


# -- masked auto-regressive heads -----------------------------------------


def _heads_and_inputs(small: ModelConfig, n: int, seed: int = 0):
    torch.manual_seed(seed)
    heads = AutoregressiveHeads(small.lstm_size, small.head_width, small.head_hidden)
    _sharpen(heads)
    features = torch.randn(n, small.head_width)
    return heads, features


def test_sampled_actions_never_take_a_value_masked_by_the_env_or_a_rule(small):
    n = 10_000
    heads, features = _heads_and_inputs(small, n)
    masks = random_head_masks((n,), p_legal=0.5, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        actions = AutoregressiveMaskedHeads(heads(features), masks, heads).sample().numpy()
    masks = masks.numpy().astype(bool)
    fired_rules = 0
    for row in range(n):
        forbidden = _rule_forbidden(actions[row])
        for h, (o, size) in enumerate(zip(HEAD_OFFSETS, HEAD_SIZES)):
            env = masks[row, o:o + size]
            legal = {v for v in np.flatnonzero(env) if v not in forbidden[h]} or set(np.flatnonzero(env))
            assert actions[row, h] in legal, (row, HEAD_NAMES[h])
            fired_rules += bool(forbidden[h] & set(np.flatnonzero(env)))
    assert fired_rules > n // 10  # the rules were exercised, not vacuously true


def test_a_head_with_one_legal_value_always_takes_it(small):
    n = 2_000
    heads, features = _heads_and_inputs(small, n)
    masks = random_head_masks((n,), p_legal=0.5, generator=torch.Generator().manual_seed(2))
    only = torch.randint(0, 1 << 30, (n, NUM_HEADS)) % torch.tensor(HEAD_SIZES)
    for h, (o, size) in enumerate(zip(HEAD_OFFSETS, HEAD_SIZES)):
        if h % 2 == 0:  # every other head: a single legal value
            masks[:, o:o + size] = 0
            masks[torch.arange(n), o + only[:, h]] = 1
    dist = AutoregressiveMaskedHeads(heads(features), masks, heads)
    for actions in (dist.sample(), dist.mode):
        for h in range(0, NUM_HEADS, 2):
            assert torch.equal(actions[:, h], only[:, h]), HEAD_NAMES[h]


def test_rules_give_way_to_the_env_mask_when_they_would_leave_nothing(small):
    heads, features = _heads_and_inputs(small, 500)
    masks = torch.ones(500, MASK_SIZE, dtype=torch.int8)
    fire, move = HEAD_INDEX["fire"], HEAD_INDEX["move_type"]
    masks[:, HEAD_OFFSETS[fire]] = 0  # must fire ...
    masks[:, HEAD_OFFSETS[move]:HEAD_OFFSETS[move] + HEAD_SIZES[move]] = 0
    masks[:, HEAD_OFFSETS[move] + HEADS[move].values.index("sprint")] = 1  # ... and may only sprint
    dist = AutoregressiveMaskedHeads(heads(features), masks, heads)
    action = dist.sample()
    assert (action[:, move] == HEADS[move].values.index("sprint")).all()
    assert torch.isfinite(dist.log_prob(action)).all()


def test_teacher_forced_log_prob_equals_the_sampling_pass(small):
    heads, features = _heads_and_inputs(small, 4_000)
    masks = random_head_masks((4_000,), generator=torch.Generator().manual_seed(3))
    dist = AutoregressiveMaskedHeads(heads(features), masks, heads)
    action, sampled_lp = dist.sample_and_log_prob()
    per_head = dist.head_log_prob(action.clone())
    assert per_head.shape == (4_000, NUM_HEADS)
    torch.testing.assert_close(dist.log_prob(action.clone()), sampled_lp, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(per_head.sum(-1), sampled_lp, rtol=1e-5, atol=1e-5)
    _, decoded_per_head = heads.decode(heads(features), masks.bool())
    greedy = dist.mode
    torch.testing.assert_close(dist.head_log_prob(greedy), decoded_per_head, rtol=1e-5, atol=1e-5)


def test_sampled_values_follow_each_heads_probabilities(small):
    """Gumbel-max sampling draws each head's value with the probability its log-softmax gives."""
    n = 20_000
    heads, features = _heads_and_inputs(small, 1)
    masks = random_head_masks((1,), generator=torch.Generator().manual_seed(5)).bool()
    with torch.no_grad():
        action = AutoregressiveMaskedHeads(heads(features).expand(n, -1), masks.expand(n, -1), heads).sample()
        # the first head has no earlier value: one distribution for every draw
        logp, _ = heads.teacher_forced(heads(features), masks, action[:1])
    first = HEAD_OFFSETS.index(0)
    expected = logp[0, first, :HEAD_SIZES[first]].exp()
    seen = torch.bincount(action[:, first], minlength=HEAD_SIZES[first]).double() / n
    assert expected.min() < 0.9  # a head with a real choice
    torch.testing.assert_close(seen, expected.double(), atol=0.015, rtol=0)
    for h, size in enumerate(HEAD_SIZES):  # and every value any head takes is one it may take
        assert int(action[:, h].max()) < size


def test_an_earlier_heads_value_changes_a_later_heads_distribution(small):
    heads, features = _heads_and_inputs(small, 1)
    masks = torch.ones(1, MASK_SIZE, dtype=torch.bool)
    action = torch.zeros(1, NUM_HEADS, dtype=torch.long)
    other = action.clone()
    other[0, HEAD_INDEX["gun_yaw"]] = 5  # no rule looks at gun_yaw: only the embedding can carry it
    logp, _ = heads.teacher_forced(features, masks, action)
    logp_other, _ = heads.teacher_forced(features, masks, other)
    later = HEAD_INDEX["posture"]
    assert not torch.allclose(logp[0, later], logp_other[0, later])
    first = HEAD_INDEX["fire"]
    torch.testing.assert_close(logp[0, first], logp_other[0, first])  # and never a head before it


def test_entropy_is_per_head_and_sums_to_the_total(small):
    heads, features = _heads_and_inputs(small, 300)
    with torch.no_grad():  # uniform heads: entropy is log(number of legal values)
        heads.w2.zero_()
        heads.b2.zero_()
    masks = random_head_masks((300,), generator=torch.Generator().manual_seed(4))
    action = AutoregressiveMaskedHeads(heads(features), masks, heads).sample()
    dist = AutoregressiveMaskedHeads(heads(features), masks, heads, action=action)
    per_head = dist.head_entropy()
    torch.testing.assert_close(per_head.sum(-1), dist.entropy())
    legal_counts = dist.legal_values(action).sum(-1).float()
    torch.testing.assert_close(per_head, legal_counts.log(), rtol=1e-5, atol=1e-5)


# -- encoders -------------------------------------------------------------


def test_the_depth_encoder_is_its_convolutions_over_the_image(small):
    """With a gradient the patch layer runs as a linear layer over 4x4 patches: the same numbers as the
    convolution its weights belong to (and so the same snapshot layout), for every leading shape."""
    torch.manual_seed(0)
    encoder = DepthEncoder([4, 6], 8)
    depth = torch.rand(3, 2, *DEPTH_SHAPE)
    x = depth.reshape(-1, 1, *DEPTH_SHAPE)
    for layer in encoder.convs:
        x = layer(x)
    reference = encoder.out(x.flatten(1)).reshape(3, 2, -1)
    torch.testing.assert_close(encoder(depth), reference, rtol=1e-5, atol=1e-6)  # with grad: the linear layer
    with torch.no_grad():  # without: the convolution
        torch.testing.assert_close(encoder(depth), reference, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(encoder(depth.half()), encoder(depth.half().float()))


def test_rolling_the_lidar_ring_rolls_the_conv_features(small):
    torch.manual_seed(0)
    encoder = LidarEncoder([4, 4, 4], 8)
    lidar = torch.rand(3, *LIDAR_SHAPE)
    features = encoder.conv_features(lidar)
    for shift in (1, 5, -7):
        rolled = encoder.conv_features(torch.roll(lidar, shift * encoder.total_stride, dims=-2))
        torch.testing.assert_close(rolled, torch.roll(features, shift, dims=-1), rtol=1e-5, atol=1e-6)


def test_the_lidar_ring_has_no_seam(small):
    torch.manual_seed(0)
    encoder = LidarEncoder([4, 4, 4], 8)
    first_conv = encoder.convs[0]
    lidar = torch.rand(1, *LIDAR_SHAPE)
    touched = lidar.clone()
    touched[0, LIDAR_SHAPE[0] - 1] += 1.0  # ray 143 is ray 0's neighbour
    out = first_conv(lidar.transpose(-1, -2))[0, :, 0]
    out_touched = first_conv(touched.transpose(-1, -2))[0, :, 0]
    assert not torch.allclose(out, out_touched)
    # turning the ring by one stride of the first conv turns its output by one position
    full = first_conv(lidar.transpose(-1, -2))
    stride = first_conv.stride[0]
    turned = first_conv(torch.roll(lidar, stride, dims=-2).transpose(-1, -2))
    torch.testing.assert_close(turned, torch.roll(full, 1, dims=-1))


# -- recurrent core -------------------------------------------------------


def _encode(policy, td):
    policy.trunk.module[0](td)  # the encoders alone, writing the LSTM's input
    return td


def test_lstm_state_is_carried_across_steps_and_reset_at_episode_start(small):
    policy = _policy(small)
    keys, core = policy.keys, policy.networks.core
    td = _encode(policy, fake_batch(keys, (3,), small.lstm_size))
    core(td)
    first = td.get(keys.agent(keys.core)).clone()
    td.set(keys.agent(keys.hidden), td.get(("next", *keys.agent(keys.hidden))))
    td.set(keys.agent(keys.cell), td.get(("next", *keys.agent(keys.cell))))
    core(td)
    carried = td.get(keys.agent(keys.core)).clone()
    assert not torch.allclose(carried, first)  # same input, other state: other output
    td.set(keys.is_init, torch.ones(3, 1, dtype=torch.bool))
    core(td)
    torch.testing.assert_close(td.get(keys.agent(keys.core)), first)  # is_init: state zeroed


def _rollout_steps(policy, data: TensorDict) -> TensorDict:
    """Run the actor one step at a time over data [B, T] as a collector does, storing each step's input state."""
    keys = policy.keys
    h_key, c_key = keys.agent(keys.hidden), keys.agent(keys.cell)
    steps = []
    h = c = None
    for t in range(data.shape[1]):
        td = data[:, t].clone()
        if h is not None:
            reset = td.get(keys.is_init).view(-1, *([1] * (h.ndim - 1)))
            td.set(h_key, torch.where(reset, 0.0, h))  # the primer stores zeros at a reset
            td.set(c_key, torch.where(reset, 0.0, c))
        with torch.no_grad():
            policy.actor(td)
        h, c = td.get(("next", *h_key)), td.get(("next", *c_key))
        steps.append(td)
    return torch.stack(steps, dim=1)


def test_sequence_mode_over_t_steps_equals_t_single_steps(small):
    policy = _policy(small)
    keys = policy.keys
    data = fake_batch(keys, (3, 7), small.lstm_size)
    is_init = torch.zeros(3, 7, 1, dtype=torch.bool)
    is_init[:, 0] = True
    is_init[1, 4] = True  # an episode starts mid-sequence
    data.set(keys.is_init, is_init)
    stepped = _rollout_steps(policy, data)
    replay = stepped.exclude(keys.agent(keys.core), "next")
    with set_recurrent_mode(True), torch.no_grad():
        policy.trunk(replay)
    torch.testing.assert_close(replay.get(keys.agent(keys.core)), stepped.get(keys.agent(keys.core)),
                               rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(replay.get(("next", *keys.agent(keys.hidden))),
                               stepped.get(("next", *keys.agent(keys.hidden))), rtol=1e-5, atol=1e-6)
    with set_recurrent_mode(True), torch.no_grad():  # the loss's view: the collected log-probs, teacher-forced
        dist = policy.actor.get_dist(stepped.exclude(keys.agent(keys.core), "next"))
        log_prob = dist.log_prob(stepped.get(keys.agent(keys.action)))
    torch.testing.assert_close(log_prob, stepped.get(keys.agent(keys.log_prob)), rtol=1e-5, atol=1e-5)


def test_primer_registers_the_state_under_the_group(small):
    policy = _policy(small)
    primer = policy.make_tensordict_primer()
    keys = policy.keys
    for name in (keys.hidden, keys.cell):
        assert primer.primers[keys.agent(name)].shape == (*keys.group_shape, small.lstm_size)


# -- TorchRL plumbing -----------------------------------------------------


def _training_batch(policy, sequences: int, steps: int, seed: int = 0) -> TensorDict:
    keys = policy.keys
    g = torch.Generator().manual_seed(seed)
    data = fake_batch(keys, (sequences, steps), policy.config.lstm_size, generator=g)
    is_init = torch.zeros(sequences, steps, 1, dtype=torch.bool)
    is_init[:, 0] = True
    data.set(keys.is_init, is_init)
    stepped = _rollout_steps(policy, data)
    nxt = fake_batch(keys, (sequences, steps), policy.config.lstm_size, generator=g)
    agents = (sequences, steps, *keys.group_shape, 1)
    done = torch.zeros(agents, dtype=torch.bool)
    done[:, -1] = True
    nxt.update({
        keys.is_init: torch.zeros(sequences, steps, 1, dtype=torch.bool),
        keys.agent(keys.hidden): stepped.get(("next", *keys.agent(keys.hidden))),
        keys.agent(keys.cell): stepped.get(("next", *keys.agent(keys.cell))),
        keys.agent("reward"): torch.randn(agents, generator=g),
        keys.agent("done"): done,
        keys.agent("terminated"): done.clone(),
    })
    batch = stepped.exclude("next", keys.agent(keys.core), keys.agent(keys.features), keys.agent(keys.head_input))
    batch.set("next", nxt)
    return batch


@pytest.mark.parametrize("shared_trunk", [True, False])
def test_clip_ppo_loss_with_gae_gives_finite_losses_and_gradients_for_every_parameter(small, shared_trunk):
    policy = _policy(small)
    batch = _training_batch(policy, sequences=2, steps=6)
    gae = GAE(gamma=0.99, lmbda=0.95, value_network=policy.value)
    gae.set_keys(**policy.keys.advantage_keys())
    with torch.no_grad(), set_recurrent_mode(True):
        gae(batch)
    loss = policy.ppo_loss(shared_trunk=shared_trunk, clip_epsilon=0.2, entropy_coeff=0.01)
    out = loss(batch)
    total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
    for name in ("loss_objective", "loss_critic", "loss_entropy", "entropy"):
        assert torch.isfinite(out[name]).all(), name
    assert abs(out["kl_approx"].item()) < 1e-4  # the loss scores what the actor sampled
    total.backward()
    for name, p in policy.networks.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


@pytest.mark.parametrize("deactivate_vmap", [False, True])
def test_gae_in_recurrent_mode_values_the_collected_steps(small, deactivate_vmap):
    policy = _policy(small)
    keys = policy.keys
    batch = _training_batch(policy, sequences=2, steps=5)
    gae = GAE(gamma=0.99, lmbda=0.95, value_network=policy.value, deactivate_vmap=deactivate_vmap)
    gae.set_keys(**keys.advantage_keys())
    with torch.no_grad(), set_recurrent_mode(True):
        gae(batch)
    stepped = _rollout_steps(policy, batch.exclude(keys.agent(keys.value), "next"))
    expected = policy.value_head(stepped).get(keys.agent(keys.value))
    torch.testing.assert_close(batch.get(keys.agent(keys.value)), expected, rtol=1e-5, atol=1e-6)
    assert torch.isfinite(batch.get(keys.agent("advantage"))).all()


def test_a_collector_runs_the_actor_on_the_arena_with_the_primer_and_init_tracker(small):
    policy = _policy(small)
    keys = policy.keys
    arena = PettingZooWrapper(parallel_env(map_size=(200.0, 160.0), max_steps=5), device="cpu")
    env = TransformedEnv(arena, Compose(InitTracker(), policy.make_tensordict_primer()))
    collector = Collector(env, policy.actor, frames_per_batch=12, total_frames=12)
    data = next(iter(collector)).unsqueeze(0)
    collector.shutdown()
    action = data.get(keys.agent(keys.action))
    masks = data.get(keys.observation_part("head_masks")).bool()
    assert masks.gather(-1, action + torch.tensor(HEAD_OFFSETS)).all()  # every value legal by the env's mask
    is_init = data.get(keys.is_init)
    assert is_init[0, 0].all() and is_init[0, 1:].any()  # episodes of 5 steps: a reset inside the batch
    # The state the policy wrote is what the next step read, or zeros where an episode started.
    written, read = data.get(("next", *keys.agent(keys.hidden)))[:, :-1], data.get(keys.agent(keys.hidden))[:, 1:]
    torch.testing.assert_close(read, written * ~is_init[:, 1:, None])
    gae = GAE(gamma=0.99, lmbda=0.95, value_network=policy.value)
    gae.set_keys(**keys.advantage_keys())
    with torch.no_grad(), set_recurrent_mode(True):
        gae(data)
    out = policy.ppo_loss()(data)
    assert abs(out["kl_approx"].item()) < 1e-4  # the loss's sequence mode scores what the collector sampled


def test_value_loss_alone_trains_the_shared_trunk(small):
    policy = _policy(small)
    batch = _training_batch(policy, sequences=2, steps=4)
    batch.set(policy.keys.agent("advantage"), torch.randn(2, 4, 2, 1))
    batch.set(policy.keys.agent("value_target"), torch.randn(2, 4, 2, 1))
    loss = policy.ppo_loss(entropy_bonus=False)
    loss(batch)["loss_critic"].backward()
    assert policy.networks.core.weight_ih.grad.abs().sum() > 0
    assert policy.networks.encoder.depth.convs[0].weight.grad.abs().sum() > 0


def test_deterministic_exploration_gives_the_greedy_action(small):
    policy = _policy(small)
    _sharpen(policy.networks.heads)
    td = fake_batch(policy.keys, (4,), small.lstm_size)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        a = policy.actor(td.clone()).get(policy.keys.agent(policy.keys.action))
        b = policy.actor(td.clone()).get(policy.keys.agent(policy.keys.action))
    assert a.shape == (4, *policy.keys.group_shape, NUM_HEADS) and a.dtype == torch.int64
    assert torch.equal(a, b)


def test_keys_are_configurable_down_to_a_flat_single_agent_tensordict(small):
    keys = PolicyKeys.for_group(None)
    policy = _policy(small, keys=keys)
    td = policy.actor(fake_batch(keys, (5,), small.lstm_size))
    assert td.get("action").shape == (5, NUM_HEADS)
    assert td.get("action_log_prob").shape == (5,)
    assert ("next", "recurrent_state_h") in td.keys(True)


# -- snapshots ------------------------------------------------------------


class _Pickled:
    """An object that only unpickling code could rebuild."""


def test_snapshot_round_trip_loads_with_weights_only(small, tmp_path):
    source, target = _policy(small, seed=1), _policy(small, seed=2)
    path = tmp_path / "policy.pt"
    save_policy_weights(source.networks, path)
    assert torch.load(path, weights_only=True).keys() == source.networks.state_dict().keys()
    load_policy_weights(target.networks, path)
    for (name, a), b in zip(source.networks.state_dict().items(), target.networks.state_dict().values()):
        assert torch.equal(a, b), name


def test_loading_a_file_that_is_not_a_state_dict_fails_clearly(small, tmp_path):
    policy = _policy(small)
    path = tmp_path / "list.pt"
    torch.save([torch.zeros(1)], path)
    with pytest.raises(SnapshotError, match="not a state dict"):
        load_policy_weights(policy.networks, path)
    path = tmp_path / "code.pt"
    torch.save({"weights": _Pickled()}, path)
    with pytest.raises(SnapshotError, match="not a weights-only torch file"):
        load_policy_weights(policy.networks, path)
    path = tmp_path / "garbage.pt"
    path.write_bytes(b"not a torch file at all")
    with pytest.raises(SnapshotError, match="not a weights-only torch file"):
        load_policy_weights(policy.networks, path)


def test_loading_a_snapshot_of_another_size_names_the_mismatch(small, tmp_path):
    policy = _policy(small)
    bigger = _policy(dataclasses.replace(small, lstm_size=small.lstm_size * 2))
    path = tmp_path / "bigger.pt"
    save_policy_weights(bigger.networks, path)
    with pytest.raises(SnapshotError, match=r"shape mismatches: .*core\.weight_hh"):
        load_policy_weights(policy.networks, path)
    state = policy.networks.state_dict()
    state["extra.weight"] = state.pop("value_head.0.weight")
    torch.save(state, path)
    with pytest.raises(SnapshotError, match=r"missing keys \['value_head\.0\.weight'\].*unexpected keys \['extra"):
        load_policy_weights(policy.networks, path)
