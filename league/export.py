"""Export a trained policy to ONNX, for a game to run without Python or torch (``docs/export.md``).

    python -m league.export SNAPSHOT|CHECKPOINT|RUN_DIR --out policy.onnx [--model small] [--opset 15]

SOURCE is a weights file (``policy:`` snapshot, ``models.snapshots``), a
training checkpoint (``update-*.pt``) or a training run's directory, whose
newest readable checkpoint is used. A run's model sizes and decision rate
come from its ``config.yaml`` (a checkpoint inside a run's ``checkpoints/``
finds it too); otherwise ``--model`` names the preset of ``conf/model`` and
``--decision-hz`` the rate. The graph is checked with ``onnx.checker`` and,
unless ``--no-verify``, run once through onnxruntime against torch.
"""

from __future__ import annotations

from pathlib import Path

import torch

from league.cli import ArgumentParser
from models.config import ModelConfig, load_model_config
from models.export import OPSET


def resolve_source(source: Path, model: str | None) -> tuple[dict, ModelConfig, float, Path]:
    """(the networks' state dict, model config, decision rate, file) of a snapshot, checkpoint or run."""
    from envs.config import ArenaConfig
    from league.runs import RunError, find_weights
    from models.snapshots import read_policy_weights

    try:
        weights = find_weights(source)
        config = None if model else weights.config()
    except RunError as err:
        raise SystemExit(str(err)) from None
    state = read_policy_weights(weights.path)  # SnapshotError names what is wrong
    if config is not None:
        return state, config.model, float(config.env.decision_hz), weights.path
    return state, load_model_config(model or "default"), float(ArenaConfig().decision_hz), weights.path


def export(source: Path, out: Path, model: str | None = None, decision_hz: float | None = None,
           opset: int = OPSET, verify: bool = True):
    """Export ``source`` to ``out``; returns the onnx ModelProto."""
    from models.export import export_onnx
    from models.policy import PolicyKeys, build_policy
    from models.snapshots import SnapshotError

    weights, config, hz, path = resolve_source(source, model)
    networks = build_policy(config, PolicyKeys.for_group(None)).networks
    try:
        networks.load_state_dict(weights)
    except RuntimeError as err:
        raise SnapshotError(f"{path} does not fit model config {model or 'default'} (another preset? --model): "
                            f"{str(err).splitlines()[0]}") from None
    networks.eval().requires_grad_(False)
    proto = export_onnx(networks, config, out, decision_hz=hz if decision_hz is None else decision_hz,
                        source=str(path), opset=opset)
    if verify:
        verify_export(networks, config, out)
    return proto


def verify_export(networks, config: ModelConfig, path: Path, batch: int = 8, atol: float = 1e-4) -> None:
    """Run the exported file and the torch module on one random batch (random noise): same actions, close
    log-probs, values and states; raises AssertionError otherwise."""
    import numpy as np

    from league.onnx_player import OnnxPolicy
    from models.export import INPUTS
    from models.fake_data import fake_batch
    from models.heads import gumbel_noise
    from models.policy import PolicyKeys, PolicyStep

    generator = torch.Generator().manual_seed(0)
    td = fake_batch(PolicyKeys.for_group(None), (batch,), config.lstm_size, generator)
    inputs = {name: td.get(("observation", name)).float() for name in INPUTS[:6]}
    inputs["h"] = torch.randn(batch, config.lstm_size, generator=generator) * 0.5
    inputs["c"] = torch.randn(batch, config.lstm_size, generator=generator) * 0.5
    inputs["noise"] = gumbel_noise((batch,), generator)
    with torch.no_grad():
        expected = PolicyStep(networks)(*(inputs[name] for name in INPUTS))
    got = OnnxPolicy(path).run({k: v.numpy() for k, v in inputs.items()}, inputs["h"].numpy(), inputs["c"].numpy(),
                               inputs["noise"].numpy())
    if not np.array_equal(got[0], expected[0].numpy()):
        raise AssertionError(f"{path}: onnxruntime and torch chose different actions")
    for name, a, b in zip(("log_prob", "value", "h_out", "c_out"), got[1:], expected[1:]):
        if not np.allclose(a, b.numpy(), atol=atol, rtol=0):
            raise AssertionError(f"{path}: onnxruntime and torch differ in {name} by {np.abs(a - b.numpy()).max()}")


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser("league.export", __doc__)
    parser.add_argument("source", type=Path, help="a weights file, a training checkpoint or a run directory")
    parser.add_argument("--out", type=Path, default=Path("policy.onnx"))
    parser.add_argument("--model", default=None,
                        help="model preset of conf/model or a yaml file (default: the run's, else default)")
    parser.add_argument("--decision-hz", type=float, default=None, help="default: the run's, else 10")
    parser.add_argument("--opset", type=int, default=OPSET, help=f"ONNX opset (default {OPSET}; Unity: 7-15)")
    parser.add_argument("--no-verify", action="store_true", help="skip the onnxruntime-vs-torch check")
    args = parser.parse_args(argv)
    from models.snapshots import SnapshotError

    try:
        export(args.source, args.out, args.model, args.decision_hz, args.opset, verify=not args.no_verify)
    except SnapshotError as err:
        raise SystemExit(str(err)) from None
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB, opset {args.opset})")
    print(f"next: python -m league.evaluate onnx:{args.out} --opponent bt_easy   # plays it through onnxruntime")


if __name__ == "__main__":
    main()
