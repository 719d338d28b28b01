"""Speed of the policy on CPU, one thread.

Inference: one collector step over a batch of agent observations, no grad,
actions sampled: the acting step that collectors and players run
(``Policy.acting()``: action, log-prob, value, next LSTM state) and, for
comparison, TorchRL's ``ProbabilisticActor`` that the loss uses (action and
log-prob only); and the frozen step, the same step through the onnxruntime
session that every frozen policy acts through (evaluation, the league's
opponents: ``league.players.FrozenPolicy``), from observation dicts as players
get them. Training: ``ClipPPOLoss`` forward + backward
(actor teacher-forced log-prob and entropy, value; the LSTM in recurrent mode)
over a batch of sequences. Both count agent-steps per second.

    python benchmarks/policy.py                 # the default size, about 10 s
    python benchmarks/policy.py --model small --seconds 1
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from models.config import load_model_config  # noqa: E402
from models.fake_data import fake_batch  # noqa: E402
from league.players import FrozenPolicy  # noqa: E402
from models.export import INPUTS  # noqa: E402
from models.policy import Policy, PolicyKeys, build_policy  # noqa: E402


def _agents(policy: Policy) -> int:
    return math.prod(policy.keys.group_shape)


def _rate(step, samples: int, seconds: float) -> float:
    step()  # warm-up
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        done += 1
    return done * samples / (time.perf_counter() - start)


def inference_rate(module, policy: Policy, envs: int, seconds: float) -> float:
    td = fake_batch(policy.keys, (envs,), policy.config.lstm_size).exclude(policy.keys.agent(policy.keys.action))

    def step():
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            module(td.select(*td.keys(True, True)))  # a fresh tensordict, as a collector step gives

    return _rate(step, envs * _agents(policy), seconds)


def frozen_rate(policy: Policy, samples: int, seconds: float) -> float:
    frozen = FrozenPolicy(policy.config, None, weights=policy.networks.state_dict())
    td = fake_batch(PolicyKeys.for_group(None), (samples,), policy.config.lstm_size)
    parts = {name: td.get(("observation", name)).numpy() for name in INPUTS[:6]}
    observations = [{name: value[i] for name, value in parts.items()} for i in range(samples)]
    h = c = torch.zeros(samples, policy.config.lstm_size)
    return _rate(lambda: frozen.act(observations, h, c), samples, seconds)


def training_rate(policy: Policy, sequences: int, steps: int, seconds: float) -> float:
    keys = policy.keys
    td = fake_batch(policy.keys, (sequences, steps), policy.config.lstm_size)
    with torch.no_grad():
        policy.actor(td)
    advantage = torch.randn(*td.get(keys.agent(keys.log_prob)).shape, 1)
    td.set(keys.agent("advantage"), advantage)
    td.set(keys.agent("value_target"), advantage.clone())
    loss = policy.ppo_loss(clip_epsilon=0.2, entropy_coeff=0.01)
    params = list(policy.networks.parameters())

    def step():
        out = loss(td)
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        grads = torch.autograd.grad(total, params, allow_unused=True)
        del grads

    return _rate(step, sequences * steps * _agents(policy), seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="default", help="conf/model/<name>.yaml or a yaml path")
    parser.add_argument("--seconds", type=float, default=4.0, help="time per measurement")
    parser.add_argument("--envs", type=int, default=32, help="inference: envs per step (x2 agents)")
    parser.add_argument("--sequences", type=int, default=16, help="training: sequences per batch (x2 agents)")
    parser.add_argument("--steps", type=int, default=32, help="training: steps per sequence")
    args = parser.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy = build_policy(load_model_config(args.model))
    agents = _agents(policy)
    n_params = sum(p.numel() for p in policy.networks.parameters())
    print(f"model {args.model}: {n_params:,} parameters, 1 thread")
    batch = f"batch {args.envs * agents} = {args.envs} envs x {agents} agents, one step"
    rate = inference_rate(policy.acting(), policy, args.envs, args.seconds)
    print(f"inference: {rate:,.0f} samples/s  (the acting step, Policy.acting(); {batch})")
    rate = inference_rate(policy.actor, policy, args.envs, args.seconds)
    print(f"           {rate:,.0f} samples/s  (TorchRL's ProbabilisticActor, the loss's actor, same batch)")
    rate = frozen_rate(policy, args.envs * agents, args.seconds)
    print(f"           {rate:,.0f} samples/s  (the frozen step: the acting step through onnxruntime, as "
          f"evaluation and the league's opponents act; same batch)")
    rate = training_rate(policy, args.sequences, args.steps, args.seconds)
    print(f"training:  {rate:,.0f} samples/s  (ClipPPOLoss forward+backward, {args.sequences} x {agents} "
          f"sequences of {args.steps} steps)")


if __name__ == "__main__":
    main()
