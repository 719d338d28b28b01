"""The policy as one plain-tensor module, for ONNX export (``docs/export.md``).

:class:`models.policy.PolicyStep` wraps the trained :class:`models.policy.PolicyNetworks`
(the same encoder, LSTM weights, heads, rule table and value head, no copies)
and runs one decision step on plain tensors, with no tensordict, no TorchRL
and no Python-side randomness, so that ``torch.onnx.export`` traces the whole
step, the auto-regressive chain of the nine heads included, into one graph
(the collectors and the evaluation run the same step, so what is exported is
what was measured):

    inputs   basic [B,124]  opponent [B,99]  env [B,301]  depth [B,40,80]  lidar [B,144,3]
             head_masks [B,58] (0/1 float)  h [B,L]  c [B,L]  noise [B,9,17] (standard Gumbel samples)
    outputs  action [B,9] int64  log_prob [B,9]  value [B]  h_out [B,L]  c_out [B,L]

Head ``h`` picks ``argmax(log_prob_h + noise[:, h, :size_h])`` over its legal
values (the env mask AND the rule table over the values chosen before it,
with the fallback of ``models/heads.py``): Gumbel-max, so Gumbel noise
samples from the policy and zero noise gives the greedy action, the one
``ExplorationType.DETERMINISTIC`` gives. ``log_prob`` is each head's
log-probability of its chosen value (their sum is the action's, as PPO
stores it). A masked value is never chosen, whatever the noise. The LSTM
state is an input and an output: the caller keeps it per agent and passes
zeros at the start of a match (the ``is_init`` of training).

:func:`export_onnx` writes the ONNX file with the metadata of
:func:`export_metadata`; ``onnx`` and ``onnxruntime`` are the optional
``export`` extra (``pip install -e '.[export]'``).
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import asdict

import torch
from torch import nn

from envs.spaces import (BASIC, DEPTH_SHAPE, ENV, HEAD_OFFSETS, HEADS, LIDAR_CHANNELS, LIDAR_SHAPE, MASK_SIZE,
                         NUM_HEADS, OPPONENT)
from models.config import ModelConfig
from models.heads import MAX_HEAD
from models.policy import PolicyStep

FORMAT = "arena-league-policy"
FORMAT_VERSION = 1
OPSET = 15  # the newest opset Unity's inference engine (Sentis / Inference Engine) imports: 7-15
INPUTS = ("basic", "opponent", "env", "depth", "lidar", "head_masks", "h", "c", "noise")
OUTPUTS = ("action", "log_prob", "value", "h_out", "c_out")
NOISE_SHAPE = (NUM_HEADS, MAX_HEAD)
EXPORT_INSTALL_HINT = "pip install -e '.[export]'"


def input_shapes(lstm_size: int) -> dict[str, tuple[int, ...]]:
    """Each input's shape without the batch axis."""
    return {"basic": (BASIC.size,), "opponent": (OPPONENT.size,), "env": (ENV.size,), "depth": DEPTH_SHAPE,
            "lidar": LIDAR_SHAPE, "head_masks": (MASK_SIZE,), "h": (lstm_size,), "c": (lstm_size,),
            "noise": NOISE_SHAPE}


def output_shapes(lstm_size: int) -> dict[str, tuple[int, ...]]:
    return {"action": (NUM_HEADS,), "log_prob": (NUM_HEADS,), "value": (), "h_out": (lstm_size,),
            "c_out": (lstm_size,)}


def example_inputs(lstm_size: int, batch: int = 2) -> tuple[torch.Tensor, ...]:
    """Zero observations, all-legal masks, zero state and zero noise: tracing inputs."""
    shapes = input_shapes(lstm_size)
    tensors = {name: torch.zeros(batch, *shape) for name, shape in shapes.items()}
    tensors["head_masks"] = torch.ones(batch, MASK_SIZE)
    return tuple(tensors[name] for name in INPUTS)


def export_metadata(config: ModelConfig, decision_hz: float, source: str = "") -> dict[str, str]:
    """The model's ``metadata_props``: every value a string, the structured ones JSON."""
    def slots(table):
        return [{"name": s.name, "offset": table.offset(s.name), "size": s.size, "meaning": s.meaning}
                for s in table.slots]

    observation = {
        "basic": {"shape": [BASIC.size], "slots": slots(BASIC)},
        "opponent": {"shape": [OPPONENT.size], "slots": slots(OPPONENT)},
        "env": {"shape": [ENV.size], "slots": slots(ENV)},
        "depth": {"shape": list(DEPTH_SHAPE),
                  "meaning": "distance along each pixel's ray / depth range (1 = nothing within range); "
                             "row 0 at the top, column 0 at the left of the view (90 x 45 degrees)"},
        "lidar": {"shape": list(LIDAR_SHAPE), "channels": list(LIDAR_CHANNELS),
                  "meaning": "ray i at local angle 360 * i / rays degrees (0 forward, counter-clockwise), 0.5 m "
                             "above the feet; distance / range (1 = nothing hit); hit kind (obstacle kind index "
                             "+ 1) / 8, 1 for the opponent, 0 for nothing; obstacle height / 10 m"},
        "scaling": "every value is scaled into [-1, 1] (depth and lidar [0, 1]) as envs/spaces.py describes",
    }
    heads = [{"name": h.name, "offset": o, "size": h.size, "values": list(h.values), "meaning": h.meaning}
             for h, o in zip(HEADS, HEAD_OFFSETS)]
    io = {
        "inputs": {name: ["batch", *shape] for name, shape in input_shapes(config.lstm_size).items()},
        "outputs": {name: ["batch", *shape] for name, shape in output_shapes(config.lstm_size).items()},
        "head_masks": "float 0/1, head h's legal values at [offset, offset + size) (heads' offsets)",
        "noise": "standard Gumbel samples -log(-log(u)), u uniform in (0, 1), for head h in noise[:, h, :size]; "
                 "zeros give the greedy action",
        "state": "h, c: zeros at the start of a match, then the previous call's h_out, c_out (per agent)",
        "action": "int64, one value index per head, in heads order",
        "log_prob": "each head's log-probability of its chosen value (the action's is their sum)",
    }
    return {
        "format": FORMAT,
        "format_version": str(FORMAT_VERSION),
        "observation_layout": json.dumps(observation),
        "heads": json.dumps(heads),
        "io": json.dumps(io),
        "lstm_size": str(config.lstm_size),
        "decision_hz": repr(float(decision_hz)),
        "model_config": json.dumps(asdict(config)),
        "source": str(source),
    }


def export_onnx(networks: nn.Module, config: ModelConfig, path: str | os.PathLike, decision_hz: float = 10.0,
                source: str = "", opset: int = OPSET):
    """Write ``networks`` as an ONNX file at ``path`` (checked by ``onnx.checker``); returns the ModelProto."""
    import onnx

    module = PolicyStep(networks).eval()
    dynamic = {name: {0: "batch"} for name in (*INPUTS, *OUTPUTS)}
    with torch.no_grad(), warnings.catch_warnings():
        # the TorchScript exporter is deprecated in favour of the dynamo one, but it traces the loop over the
        # heads into a flat graph of plain opset-15 operators (docs/export.md)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(module, example_inputs(config.lstm_size), str(path), input_names=list(INPUTS),
                          output_names=list(OUTPUTS), dynamic_axes=dynamic, opset_version=opset, dynamo=False,
                          do_constant_folding=True)
    model = onnx.load(str(path))
    for output in model.graph.output:  # the tracer leaves the state's width symbolic
        for dim, size in zip(output.type.tensor_type.shape.dim[1:], output_shapes(config.lstm_size)[output.name]):
            dim.dim_value = size
    for key, value in export_metadata(config, decision_hz, source).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    model.producer_name = "arena-league"
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, str(path))
    return model
