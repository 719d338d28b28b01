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
:func:`export_metadata`; :class:`StepSession` traces the same step, with the
weights as inputs, into an onnxruntime session in memory, through which the
policy acts outside the loss (the collectors' :class:`models.policy.ActingStep`
and every ``league.players.FrozenPolicy``).
"""

from __future__ import annotations

import io
import json
import os
import warnings
import weakref
from dataclasses import asdict

import numpy as np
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


def _trace(networks: nn.Module, config: ModelConfig, f, opset: int = OPSET, weights_as_inputs: bool = False) -> None:
    """Trace :class:`PolicyStep` over ``networks`` into ONNX at ``f`` (a path or a binary file object);
    ``weights_as_inputs``: every weight stays an initializer a caller may override (no constant folding)."""
    module = PolicyStep(networks).eval()
    dynamic = {name: {0: "batch"} for name in (*INPUTS, *OUTPUTS)}
    with torch.no_grad(), warnings.catch_warnings():
        # the TorchScript exporter is deprecated in favour of the dynamo one, but it traces the loop over the
        # heads into a flat graph of plain opset-15 operators (docs/export.md)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(module, example_inputs(config.lstm_size), f, input_names=list(INPUTS),
                          output_names=list(OUTPUTS), dynamic_axes=dynamic, opset_version=opset, dynamo=False,
                          do_constant_folding=not weights_as_inputs, keep_initializers_as_inputs=weights_as_inputs)


def export_onnx(networks: nn.Module, config: ModelConfig, path: str | os.PathLike, decision_hz: float = 10.0,
                source: str = "", opset: int = OPSET):
    """Write ``networks`` as an ONNX file at ``path`` (checked by ``onnx.checker``); returns the ModelProto."""
    import onnx

    _trace(networks, config, str(path), opset)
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


def session_options(threads: int = 1):
    """onnxruntime's options for one policy session: ``threads`` for its operators, quiet."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    return options


class StepSession:
    """The decision step of one model config as an onnxruntime session whose weights are inputs: the graph
    is traced once per process (about a second), and every call feeds the weights the network it runs holds
    at that call, so that one session serves every network of the config and a network whose weights change
    (the learner's, after an update; a snapshot reloaded) acts with its new weights at once.

    This is how the policy acts outside the loss: the collectors' step (:class:`models.policy.ActingStep`)
    and every frozen policy (``league.players.FrozenPolicy``). At a collector's or an evaluation's batch of a
    few dozen agents it runs in about a third of the time of the same step in torch, whose cost there is the
    per-operator overhead of the heads' chain of small operators (``benchmarks/policy.py``).
    """

    def __init__(self, config: ModelConfig, threads: int = 1):
        import onnxruntime

        from models.policy import PolicyKeys, PolicyNetworks

        with torch.random.fork_rng(devices=[]):  # the tracing network's initial weights: the caller's stream is kept
            networks = PolicyNetworks(config, PolicyKeys())
        buffer = io.BytesIO()
        _trace(networks, config, buffer, weights_as_inputs=True)
        self.session = onnxruntime.InferenceSession(buffer.getvalue(), session_options(threads),
                                                    providers=["CPUExecutionProvider"])
        self.weight_names = tuple(w.name for w in self.session.get_overridable_initializers())
        _WeightFeed(PolicyStep(networks), self.weight_names)  # raises if the graph names a tensor the step lacks
        self._feeds: weakref.WeakKeyDictionary[PolicyStep, _WeightFeed] = weakref.WeakKeyDictionary()

    def run(self, step: PolicyStep, inputs: dict[str, np.ndarray]) -> list[np.ndarray]:
        """``OUTPUTS`` of ``step`` (over networks of this config) for ``inputs`` by name (``INPUTS``,
        float32, one batch axis)."""
        feed = self._feeds.get(step)
        if feed is None:
            feed = self._feeds[step] = _WeightFeed(step, self.weight_names)
        return self.session.run(list(OUTPUTS), {**inputs, **feed.arrays()})


class _WeightFeed:
    """Where each weight the graph reads lives in a step (its module's parameter or buffer table), with the
    numpy view of the tensor last found there: a view shares the tensor's memory, so an in-place update
    (an optimizer step, ``load_state_dict``) reaches it, and a tensor put in its place (as TorchRL's weight
    updates may do) is seen at the next call and viewed anew."""

    def __init__(self, step: PolicyStep, names: tuple[str, ...]):
        modules = dict(step.named_modules())
        self.slots = []
        for name in names:
            owner, _, attr = name.rpartition(".")
            module = modules.get(owner)
            table = None if module is None else (
                module._parameters if attr in module._parameters else module._buffers)
            if table is None or table.get(attr) is None:
                raise RuntimeError(f"the traced step reads a weight {name!r} that the policy does not have")
            self.slots.append((name, table, attr))
        self.seen: dict[str, tuple[torch.Tensor, int, np.ndarray]] = {}

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for name, table, attr in self.slots:
            tensor = table[attr]
            seen = self.seen.get(name)
            if seen is None or seen[0] is not tensor or seen[1] != tensor.data_ptr():
                seen = self.seen[name] = (tensor, tensor.data_ptr(), tensor.detach().numpy())
            out[name] = seen[2]
        return out


_SESSIONS: dict[str, StepSession] = {}


def step_session(config: ModelConfig) -> StepSession:
    """The process's one :class:`StepSession` of ``config`` (one thread), traced at its first use."""
    key = json.dumps(asdict(config), sort_keys=True)
    if key not in _SESSIONS:
        _SESSIONS[key] = StepSession(config)
    return _SESSIONS[key]
