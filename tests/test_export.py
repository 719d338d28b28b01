"""ONNX export (python -m league.export, models/export.py) and onnx: players (league/onnx_player.py).

The small model's weights are drawn wider than at initialisation (a fresh policy is near uniform, so its
greedy choices would hang on tiny logit gaps): the heads have clear preferences, like a trained policy.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

import onnx

from envs import AGENTS, parallel_env
from envs.actions import random_legal_actions
from envs.spaces import HEAD_NAMES, HEAD_OFFSETS, HEAD_SIZES, MASK_SIZE
from league import export as export_cli
from league.match import play_matches
from league.onnx_player import OnnxModelError, OnnxPlayer, OnnxPolicy
from league.players import FrozenPolicy, make_player_factory
from league.train.checkpoints import save_checkpoint
from league.train.config import TrainConfig
from models.config import load_model_config
from models.export import INPUTS, NOISE_SHAPE, OPSET, export_onnx
from models.heads import gumbel_noise
from models.fake_data import fake_batch, random_head_masks
from models.policy import ENCODED_PARTS, MASKS_PART, PolicyKeys, PolicyStep, build_policy
from models.rules import forbid_matrix
from models.snapshots import save_policy_weights

ARENA = dict(map_size=(200.0, 160.0), max_steps=100)
RECORDED_STEPS = 1000  # env steps of both agents: 2,000 decisions
TOL = 1e-4
FLAT = PolicyKeys.for_group(None)


def _policy(preset: str, seed: int = 0):
    torch.manual_seed(seed)
    policy = build_policy(load_model_config(preset), FLAT)
    with torch.no_grad():
        for p in policy.networks.parameters():
            if p.ndim > 1:
                p.normal_(0.0, 1.5 / p[0].numel() ** 0.5)
    policy.networks.eval().requires_grad_(False)
    return policy


def _gumbel(rng: np.random.Generator, batch: int, scale: float = 1.0) -> np.ndarray:
    return (scale * rng.gumbel(size=(batch, *NOISE_SHAPE))).astype(np.float32)


def _stack(observations: list[dict]) -> dict[str, np.ndarray]:
    return {name: np.stack([o[name] for o in observations]).astype(np.float32) for name in INPUTS[:6]}


def _torch_step(module, obs, h, c, noise):
    with torch.no_grad():
        out = module(*(torch.from_numpy(obs[name]) for name in INPUTS[:6]), torch.as_tensor(h), torch.as_tensor(c),
                     torch.from_numpy(noise))
    return tuple(t.numpy() for t in out)


def _assert_same(got, expected, where: str) -> None:
    assert np.array_equal(got[0], expected[0]), f"{where}: actions differ"
    for name, a, b in zip(("log_prob", "value", "h_out", "c_out"), got[1:], expected[1:]):
        err = float(np.abs(a - b).max())
        assert err <= TOL, f"{where}: {name} differs by {err}"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small policy (weights of a seed whose greedy play fires), its snapshot and its export."""
    policy = _policy("small", seed=3)
    root = tmp_path_factory.mktemp("export")
    snapshot = root / "small.pt"
    save_policy_weights(policy.networks, snapshot)
    onnx_path = root / "small.onnx"
    export_cli.main([str(snapshot), "--out", str(onnx_path), "--model", "small"])
    return policy, snapshot, onnx_path


@pytest.fixture(scope="module")
def arena():
    return parallel_env(**ARENA)


@pytest.fixture(scope="module")
def recorded(small, arena):
    """1,000 steps of real matches, both agents played by the torch module with Gumbel noise: per step the
    observations, noise, whether a match starts, and torch's outputs."""
    policy, _, _ = small
    module = PolicyStep(policy.networks)
    rng = np.random.default_rng(1)
    size = policy.config.lstm_size
    steps, seed, obs, starts = [], 0, None, 0
    while len(steps) < RECORDED_STEPS:
        if obs is None or not arena.agents:
            obs, _ = arena.reset(seed=seed, options={"region": seed % 8})
            seed += 1
            h = c = np.zeros((2, size), np.float32)
            start = True
            starts += 1
        batch = _stack([obs[a] for a in AGENTS])
        noise = _gumbel(rng, 2)
        out = _torch_step(module, batch, h, c, noise)
        steps.append(dict(obs=batch, noise=noise, start=start, h=h, c=c, out=out))
        h, c, start = out[3], out[4], False
        obs, *_ = arena.step({a: out[0][i] for i, a in enumerate(AGENTS)})
    assert starts >= 5, "the recording should hold several matches"
    return steps


def test_onnxruntime_gives_torchs_actions_log_probs_values_and_state_on_recorded_matches(small, recorded):
    _, _, path = small
    session = OnnxPolicy(path)
    for greedy in (False, True):
        module = PolicyStep(small[0].networks)
        for t, step in enumerate(recorded):
            if step["start"]:
                h = c = hc = cc = np.zeros_like(step["h"])
            noise = np.zeros_like(step["noise"]) if greedy else step["noise"]
            got = session.run(step["obs"], h, c, noise)
            expected = step["out"] if not greedy else _torch_step(module, step["obs"], hc, cc, noise)
            _assert_same(got, expected, f"step {t} ({'greedy' if greedy else 'sampled'})")
            h, c = got[3], got[4]  # each carries its own state
            hc, cc = expected[3], expected[4]


def test_the_exported_step_is_the_torchrl_policys_step(small, recorded):
    """Greedy: the actor's DETERMINISTIC action, log-prob, next state and value; sampled: the actor's
    teacher-forced log-prob of each head of the sampled action."""
    policy, _, _ = small
    module = PolicyStep(policy.networks)
    keys = policy.keys
    for t, step in enumerate(recorded[:400]):
        if step["start"]:
            h = c = torch.zeros(2, policy.config.lstm_size)
        td = TensorDict({FLAT.observation_part(p): torch.from_numpy(step["obs"][p]) for p in (*ENCODED_PARTS, MASKS_PART)},
                        batch_size=[2])
        td.set(keys.is_init, torch.zeros(2, 1, dtype=torch.bool))
        td.set(keys.hidden, h)
        td.set(keys.cell, c)
        mine = _torch_step(module, step["obs"], h.numpy(), c.numpy(), np.zeros_like(step["noise"]))
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            out = policy.actor(td.clone())
            value = policy.value(td.clone()).get(keys.value).squeeze(-1)
            sampled = td.clone()
            sampled.set(keys.action, torch.from_numpy(step["out"][0]))
            head_log_prob = policy.actor.get_dist(sampled).head_log_prob(sampled.get(keys.action))
        assert np.array_equal(out.get(keys.action).numpy(), mine[0]), f"step {t}: greedy action"
        np.testing.assert_allclose(out.get(keys.log_prob).numpy(), mine[1].sum(-1), atol=TOL, rtol=0)
        np.testing.assert_allclose(value.numpy(), mine[2], atol=TOL, rtol=0)
        np.testing.assert_allclose(out.get(("next", keys.hidden)).numpy(), mine[3], atol=TOL, rtol=0)
        np.testing.assert_allclose(out.get(("next", keys.cell)).numpy(), mine[4], atol=TOL, rtol=0)
        np.testing.assert_allclose(head_log_prob.numpy(), step["out"][1], atol=TOL, rtol=0)
        h, c = torch.from_numpy(mine[3]), torch.from_numpy(mine[4])


def test_the_default_sizes_export_and_agree_over_a_batch_of_64_carrying_the_state(tmp_path):
    policy = _policy("default")
    path = tmp_path / "default.onnx"
    export_onnx(policy.networks, policy.config, path)
    session, module = OnnxPolicy(path), PolicyStep(policy.networks)
    gen, rng = torch.Generator().manual_seed(3), np.random.default_rng(3)
    h = c = hc = cc = np.zeros((64, policy.config.lstm_size), np.float32)
    for t in range(20):
        td = fake_batch(FLAT, (64,), policy.config.lstm_size, gen)
        obs = {name: td.get(("observation", name)).float().numpy() for name in INPUTS[:6]}
        noise = _gumbel(rng, 64) if t % 2 else np.zeros((64, *NOISE_SHAPE), np.float32)
        got, expected = session.run(obs, h, c, noise), _torch_step(module, obs, hc, cc, noise)
        _assert_same(got, expected, f"step {t}")
        (h, c), (hc, cc) = got[3:], expected[3:]
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        actor = policy.actor(td.clone())
    zero = np.zeros((64, policy.config.lstm_size), np.float32)
    greedy = session.run(obs, zero, zero, np.zeros((64, *NOISE_SHAPE), np.float32))
    assert np.array_equal(greedy[0], actor.get(FLAT.action).numpy())


def _legal(masks: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Per sample and head whether the chosen value is legal: env mask AND the rules over the earlier values,
    with the fallback of models/heads.py (rules give way, then an empty env mask gives way)."""
    forbid = forbid_matrix()
    ok = np.zeros(action.shape, bool)
    for b in range(len(action)):
        forbidden = np.zeros(MASK_SIZE, bool)
        for h, (o, n) in enumerate(zip(HEAD_OFFSETS, HEAD_SIZES)):
            env = masks[b, o:o + n] > 0.5
            legal = env & ~forbidden[o:o + n]
            if not legal.any():
                legal = env if env.any() else np.ones(n, bool)
            ok[b, h] = legal[action[b, h]]
            forbidden |= forbid[o + action[b, h]]
    return ok


def test_no_masked_value_is_ever_chosen_under_random_masks_and_noise(small):
    session = OnnxPolicy(small[2])
    gen, rng = torch.Generator().manual_seed(5), np.random.default_rng(5)
    size = small[0].config.lstm_size
    for round_ in range(6):
        td = fake_batch(FLAT, (256,), size, gen)
        obs = {name: td.get(("observation", name)).float().numpy() for name in INPUTS[:6]}
        masks = random_head_masks((256,), p_legal=(0.1, 0.3, 0.6)[round_ % 3], generator=gen).numpy()
        masks[:16, HEAD_OFFSETS[round_ + 1]:HEAD_OFFSETS[round_ + 1] + HEAD_SIZES[round_ + 1]] = 0  # empty: fallback
        obs["head_masks"] = masks.astype(np.float32)
        noise = _gumbel(rng, 256, scale=(1.0, 10.0, 1e6)[round_ % 3])
        noise[::7] = 3e38  # the largest float noise, on masked values too
        action, log_prob, *_ = session.run(obs, rng.normal(size=(256, size)), rng.normal(size=(256, size)), noise)
        assert _legal(masks, action).all(), f"round {round_}: a masked value was chosen"
        assert np.isfinite(log_prob).all()
        nonempty = np.array([[masks[b, o:o + n].any() for o, n in zip(HEAD_OFFSETS, HEAD_SIZES)]
                             for b in range(256)])
        in_env = np.array([[masks[b, o + action[b, h]] > 0 for h, o in enumerate(HEAD_OFFSETS)] for b in range(256)])
        assert in_env[nonempty].all()


def test_onnx_and_policy_players_of_the_same_weights_give_the_same_40_matches_greedy(small, arena):
    _, snapshot, path = small
    seeds = range(40)
    policy = play_matches(make_player_factory(f"policy:{snapshot}@small:greedy"), make_player_factory("bt_easy"),
                          seeds=seeds, arena=arena.config)
    exported = play_matches(make_player_factory(f"onnx:{path}:greedy"), make_player_factory("bt_easy"),
                            seeds=seeds, arena=arena.config)
    strip = lambda r: [(x.seed, x.region, x.side_a, x.outcome, x.length, x.shots, x.hits) for x in r.outcomes]  # noqa: E731
    assert strip(exported) == strip(policy)
    # the matches are not all alike, and the exported player acts (it shoots)
    assert len({x.length for x in policy.outcomes}) > 1 and len({x.outcome for x in policy.outcomes}) > 1
    assert policy.shots[0] > 0


def test_an_onnx_player_samples_from_its_seed_and_greedy_is_the_zero_noise_action(small, arena):
    session = OnnxPolicy(small[2])
    obs, _ = arena.reset(seed=0, options={"region": 0})
    a, b = OnnxPlayer(session), OnnxPlayer(session)
    a.reset(7)
    b.reset(7)
    assert np.array_equal(a.act(obs[AGENTS[0]]), b.act(obs[AGENTS[0]]))
    greedy = OnnxPlayer(session, greedy=True)
    greedy.reset(0)
    batch = _stack([obs[AGENTS[0]]])
    zero = np.zeros((1, session.lstm_size), np.float32)
    expected = session.run(batch, zero, zero, np.zeros((1, *NOISE_SHAPE), np.float32))[0][0]
    assert np.array_equal(greedy.act(obs[AGENTS[0]]), expected)
    assert make_player_factory(f"onnx:{small[2]}")().greedy is False


def test_the_model_carries_its_metadata_a_dynamic_batch_and_a_unity_opset(small):
    model = onnx.load(str(small[2]))
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["format"] == "arena-league-policy" and meta["format_version"] == "1"
    assert meta["lstm_size"] == "16" and float(meta["decision_hz"]) == 10.0
    heads = json.loads(meta["heads"])
    assert [h["name"] for h in heads] == list(HEAD_NAMES) and [h["size"] for h in heads] == list(HEAD_SIZES)
    layout = json.loads(meta["observation_layout"])
    assert layout["basic"]["slots"][0]["name"] == "position" and "50 m" in layout["basic"]["slots"][0]["meaning"]
    assert set(layout) >= {"basic", "opponent", "env", "depth", "lidar"}
    assert [o.version for o in model.opset_import if o.domain in ("", "ai.onnx")] == [OPSET] and 7 <= OPSET <= 15
    for value in (*model.graph.input, *model.graph.output):
        assert value.type.tensor_type.shape.dim[0].dim_param == "batch"
    onnx.checker.check_model(model, full_check=True)


def test_a_run_directory_exports_its_newest_checkpoint_with_its_own_sizes_and_rate(tmp_path):
    config = TrainConfig()
    config.model = load_model_config("small")
    config.env.decision_hz = 5.0
    (tmp_path / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(config)))
    old, new = _policy("small", seed=1), _policy("small", seed=2)
    for updates, policy in ((1, old), (2, new)):
        save_checkpoint(tmp_path / "checkpoints", {"networks": policy.networks.state_dict(),
                                                   "counters": {"frames": updates, "updates": updates},
                                                   "learner": {}, "rng": {}}, updates, keep=5)
    out = tmp_path / "run.onnx"
    export_cli.main([str(tmp_path), "--out", str(out)])
    session = OnnxPolicy(out)
    assert session.decision_hz == 5.0 and session.metadata["source"].endswith("update-00000002.pt")
    td = fake_batch(FLAT, (4,), 16, torch.Generator().manual_seed(0))
    obs = {name: td.get(("observation", name)).float().numpy() for name in INPUTS[:6]}
    zero, noise = np.zeros((4, 16), np.float32), np.zeros((4, *NOISE_SHAPE), np.float32)
    _assert_same(session.run(obs, zero, zero, noise), _torch_step(PolicyStep(new.networks), obs, zero, zero, noise),
                 "newest checkpoint")


def test_a_snapshot_of_another_preset_is_refused_naming_the_mismatch(small, tmp_path):
    with pytest.raises(SystemExit, match="does not fit"):
        export_cli.main([str(small[1]), "--out", str(tmp_path / "x.onnx")])  # small weights, default preset


def test_a_corrupt_or_foreign_onnx_file_is_refused_naming_what_is_missing(small, tmp_path):
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(small[2].read_bytes()[:500])
    with pytest.raises(OnnxModelError, match="not a readable ONNX model"):
        OnnxPolicy(corrupt)
    foreign = tmp_path / "foreign.onnx"
    torch.onnx.export(torch.nn.Linear(4, 2), (torch.zeros(1, 4),), str(foreign), input_names=["obs"],
                      output_names=["logits"], dynamo=False)
    with pytest.raises(OnnxModelError, match=r"missing inputs \['basic', 'opponent', 'env', 'depth', 'lidar', "
                                             r"'head_masks', 'h', 'c', 'noise'\]") as err:
        make_player_factory(f"onnx:{foreign}")
    assert "missing outputs ['action', 'log_prob', 'value', 'h_out', 'c_out']" in str(err.value)
    stripped = onnx.load(str(small[2]))
    del stripped.metadata_props[:]
    onnx.save(stripped, str(tmp_path / "stripped.onnx"))
    with pytest.raises(OnnxModelError, match="missing metadata: format"):
        OnnxPolicy(tmp_path / "stripped.onnx")
    with pytest.raises(OnnxModelError, match="no such file"):
        OnnxPolicy(tmp_path / "none.onnx")


def test_a_frozen_policy_acts_through_onnxruntime_as_the_torch_step_would(arena, small):
    """Evaluation and the league's opponents act through the session FrozenPolicy traces: the torch step's
    actions, sampled from the same stream (the policy's seed) or greedy, and its LSTM state, carried."""
    policy = small[0]
    observations = []
    obs, _ = arena.reset(seed=5)
    rng = np.random.default_rng(5)
    while len(observations) < 12:
        observations += [obs[a] for a in AGENTS]
        acts = random_legal_actions(rng, np.stack([obs[a]["head_masks"] for a in AGENTS]))
        obs, *_ = arena.step(dict(zip(AGENTS, acts)))
    stacked = _stack(observations)
    step = PolicyStep(policy.networks)
    for greedy in (False, True):
        frozen = FrozenPolicy(policy.config, None, greedy=greedy, weights=policy.networks.state_dict())
        frozen.seed(11)
        stream = torch.Generator().manual_seed(11)
        h = c = torch.zeros(len(observations), policy.config.lstm_size)
        for k in range(3):
            actions, h_out, c_out = frozen.act(observations, h, c)
            noise = np.zeros((len(observations), *NOISE_SHAPE), np.float32) if greedy else gumbel_noise(
                (len(observations),), stream).numpy()
            expected = _torch_step(step, stacked, h.numpy(), c.numpy(), noise)
            where = f"{'greedy' if greedy else 'sampled'}, step {k}"
            assert np.array_equal(actions, expected[0]), f"{where}: actions differ"
            assert np.abs(h_out.numpy() - expected[3]).max() <= TOL and np.abs(c_out.numpy() - expected[4]).max() <= TOL
            h, c = h_out, c_out


def test_onnx_players_of_one_model_act_in_one_batch_as_they_would_alone(arena, small):
    """act_all runs the ONNX players of one model in one session call (every lane of an evaluation): each
    keeps its own LSTM state and noise stream, sampled or greedy, so it acts as it would alone."""
    from league.players import act_all

    session = OnnxPolicy(small[2])
    obs, _ = arena.reset(seed=3)
    rng = np.random.default_rng(3)
    observations = []
    while len(observations) < 4:
        observations += [obs[a] for a in AGENTS]
        acts = random_legal_actions(rng, np.stack([obs[a]["head_masks"] for a in AGENTS]))
        obs, *_ = arena.step(dict(zip(AGENTS, acts)))
    alone = [OnnxPlayer(session, greedy=g) for g in (False, False, True, False)]
    together = [OnnxPlayer(session, greedy=g) for g in (False, False, True, False)]
    for k, (a, b) in enumerate(zip(alone, together)):
        a.reset(k)
        b.reset(k)
    for step in range(3):  # the state carries over steps, per player
        expected = [p.act(o) for p, o in zip(alone, observations)]
        for e, g in zip(expected, act_all(together, observations)):
            np.testing.assert_array_equal(e, g)
    assert len({tuple(e) for e in expected}) > 1
