"""Sizes of the policy network: the dataclass that ``conf/model/*.yaml`` mirrors.

The training program's hydra config types its ``model`` group by ``ModelConfig``
(``league.train.config.TrainConfig``); outside it, :func:`load_model_config`
reads a yaml file through the same schema, so a misspelt or unknown key is an
error that names it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, List, Mapping

from omegaconf import OmegaConf

from envs.config import bad_value
from envs.spaces import LIDAR_SHAPE

# Each lidar convolution halves the ring (stride 2), so the ring length must
# stay divisible by 2 at every layer for a roll of the ring to roll the
# features exactly.
LIDAR_STRIDE = 2


@dataclass
class ModelConfig:
    """Widths of every part of the network; see ``docs/policy.md``."""

    # Output width of each feed-forward encoder: basic, opponent and env.
    scalar_width: int = 128
    # Channels of the depth-image 2-D convolutions: the first is a 4x4 patch
    # embedding with stride 4, the others 3x3 with stride 2.
    depth_channels: List[int] = field(default_factory=lambda: [8, 16])
    # Width of the depth encoder's output (a linear layer after the convolutions).
    depth_width: int = 128
    # Channels of the lidar 1-D circular convolutions (kernel 5, stride 2 each).
    lidar_channels: List[int] = field(default_factory=lambda: [16, 16])
    # Width of the lidar encoder's output (a linear layer after the convolutions).
    lidar_width: int = 64
    # Width of the fusion layer over the concatenated encoder outputs: the LSTM's input.
    fusion_width: int = 256
    # Hidden size of the LSTM (the recurrent state carried in the tensordict).
    lstm_size: int = 128
    # Width of the policy torso and of each value embedding of the auto-regressive heads.
    head_width: int = 128
    # Hidden width of each of the nine action heads.
    head_hidden: int = 64
    # Hidden width of the value head.
    value_hidden: int = 128
    # Apply the rule table of models/rules.py on top of the env's masks
    # (false: env masks alone, the pure-RL baseline's policy).
    action_rules: bool = True

    def __post_init__(self) -> None:
        def need(ok: bool, key: str, expected: str) -> None:
            if not ok:
                raise ValueError(f"model config: {bad_value(key, getattr(self, key), expected)}")

        for f in fields(self):
            if f.name == "action_rules":
                continue
            value = getattr(self, f.name)
            if isinstance(value, (list, tuple)):
                need(len(value) > 0 and all(isinstance(v, int) and v > 0 for v in value), f.name,
                     "a non-empty list of positive integers")
            else:
                need(isinstance(value, int) and value > 0, f.name, "a positive integer")
        rays, layers = LIDAR_SHAPE[0], 0
        while rays % LIDAR_STRIDE ** (layers + 1) == 0:
            layers += 1
        need(len(self.lidar_channels) <= layers, "lidar_channels",
             f"at most {layers} layers (each of stride {LIDAR_STRIDE} halves the {rays} lidar rays, which must "
             "stay whole)")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "ModelConfig":
        """A config from a plain mapping; an unknown key is an error naming it."""
        schema = OmegaConf.structured(cls)
        try:
            merged = OmegaConf.merge(schema, OmegaConf.create(dict(values)))
        except Exception as err:  # omegaconf raises several types; all mean "bad key or value"
            raise ValueError(f"model config: {err}") from None
        return OmegaConf.to_object(merged)


CONF_DIR = Path(__file__).resolve().parent.parent / "conf" / "model"


def load_model_config(name_or_path: str | Path = "default") -> ModelConfig:
    """Read ``conf/model/<name>.yaml`` (or a yaml file path) into a :class:`ModelConfig`."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = CONF_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"model config: no file {path}")
    return ModelConfig.from_mapping(OmegaConf.to_container(OmegaConf.load(path)))
