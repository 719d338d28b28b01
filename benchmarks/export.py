"""Speed of the exported policy: onnxruntime decisions/s on one core at batch 1 and 64, beside torch's.

A decision is one agent's step (observation in, nine heads, value and new
LSTM state out). Both sides run one thread on the same random observations,
sampling with Gumbel noise: onnxruntime on the file ``league.export`` writes,
torch on ``models.policy.PolicyStep`` (the same step, eager, no grad) and
on the TorchRL actor (``policy.actor``, as ``policy:`` players and the
collectors run it). Goal: under 0.5 ms per decision at batch 1, and
onnxruntime faster than torch at both sizes.

    python benchmarks/export.py                 # the default model, about 15 s
    python benchmarks/export.py --model small --seconds 0.2
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from league.onnx_player import OnnxPolicy  # noqa: E402
from models.config import load_model_config  # noqa: E402
from models.export import INPUTS, NOISE_SHAPE, export_onnx  # noqa: E402
from models.fake_data import fake_batch  # noqa: E402
from models.policy import PolicyKeys, PolicyStep, build_policy  # noqa: E402


def _rate(step, batch: int, seconds: float) -> float:
    step()  # warm-up
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        done += 1
    return done * batch / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default="default")
    parser.add_argument("--seconds", type=float, default=2.0, help="per measurement")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64])
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    config = load_model_config(args.model)
    keys = PolicyKeys.for_group(None)
    policy = build_policy(config, keys)
    policy.networks.eval().requires_grad_(False)
    module = PolicyStep(policy.networks)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "policy.onnx"
        export_onnx(policy.networks, config, path)
        session = OnnxPolicy(path, threads=1)
        print(f"model {args.model}, one thread; decisions/s (ms per decision at batch 1)")
        for batch in args.batches:
            td = fake_batch(keys, (batch,), config.lstm_size, torch.Generator().manual_seed(0))
            obs = {name: td.get(("observation", name)).float() for name in INPUTS[:6]}
            state = torch.zeros(batch, config.lstm_size)
            noise = torch.from_numpy(np.random.default_rng(0).gumbel(size=(batch, *NOISE_SHAPE)).astype(np.float32))
            np_obs = {k: v.numpy() for k, v in obs.items()}
            np_state, np_noise = state.numpy(), noise.numpy()

            def ort_step():
                session.run(np_obs, np_state, np_state, np_noise)

            def torch_step():
                with torch.no_grad():
                    module(*(obs[name] for name in INPUTS[:6]), state, state, noise)

            def actor_step():
                with torch.no_grad():
                    policy.actor(td.select(*td.keys(True, True)))

            rates = {"onnxruntime": _rate(ort_step, batch, args.seconds),
                     "torch (PolicyStep)": _rate(torch_step, batch, args.seconds),
                     "torch (TorchRL actor)": _rate(actor_step, batch, args.seconds)}
            for name, rate in rates.items():
                per = f" ({1e3 / rate:.3f} ms)" if batch == 1 else ""
                print(f"batch {batch:3d}  {name:24s} {rate:10,.0f} decisions/s{per}")
            fastest_torch = max(v for k, v in rates.items() if k != "onnxruntime")
            print(f"batch {batch:3d}  onnxruntime / fastest torch: {rates['onnxruntime'] / fastest_torch:.2f}x")


if __name__ == "__main__":
    main()
