"""An exported policy (``python -m league.export``) played through onnxruntime.

    policy = OnnxPolicy("policy.onnx")             # refuses a file that is not such a model, naming why
    player = OnnxPlayer(policy, greedy=False)     # make_player_factory("onnx:policy.onnx")

:class:`OnnxPolicy` is one onnxruntime session (one thread); :class:`OnnxPlayer`
keeps one agent's LSTM state (zeroed at every match) and, when sampling,
draws the Gumbel noise from a generator seeded at ``reset``, like any other
player.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

import onnxruntime

from models.export import FORMAT, FORMAT_VERSION, INPUTS, NOISE_SHAPE, OUTPUTS, input_shapes, session_options


class OnnxModelError(ValueError):
    """An .onnx file that is not an exported policy of this project; the message says why."""


class OnnxPolicy:
    """An exported policy file in an onnxruntime session, checked against the export's interface."""

    def __init__(self, path: str | os.PathLike, threads: int = 1):
        self.path = Path(path)
        if not self.path.is_file():
            raise OnnxModelError(f"onnx policy {self.path}: no such file")
        try:
            self.session = onnxruntime.InferenceSession(str(self.path), session_options(threads),
                                                        providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types for an unreadable model
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise OnnxModelError(f"onnx policy {self.path}: not a readable ONNX model ({first})") from None
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        self._check()
        self.lstm_size = int(self.metadata["lstm_size"])
        self.heads = json.loads(self.metadata["heads"])
        self.decision_hz = float(self.metadata["decision_hz"])

    def _check(self) -> None:
        inputs = {i.name: i for i in self.session.get_inputs()}
        outputs = {o.name for o in self.session.get_outputs()}
        missing_in = [name for name in INPUTS if name not in inputs]
        missing_out = [name for name in OUTPUTS if name not in outputs]
        problems = []
        if missing_in:
            problems.append(f"missing inputs {missing_in}")
        if missing_out:
            problems.append(f"missing outputs {missing_out}")
        extra = sorted(set(inputs) - set(INPUTS))
        if extra:
            problems.append(f"unexpected inputs {extra}")
        if not problems:
            lstm = inputs["h"].shape[-1]
            for name, shape in input_shapes(lstm if isinstance(lstm, int) else 0).items():
                got = list(inputs[name].shape[1:])
                if isinstance(lstm, int) and got != list(shape):
                    problems.append(f"input {name!r} has shape [batch, {', '.join(map(str, got))}], "
                                    f"expected [batch, {', '.join(map(str, shape))}]")
        if self.metadata.get("format") != FORMAT:
            problems.append(f"missing metadata: format {FORMAT!r} (this is not a policy exported by league.export)")
        elif self.metadata.get("format_version") != str(FORMAT_VERSION):
            problems.append(f"format version {self.metadata.get('format_version')!r}, this code reads "
                            f"{FORMAT_VERSION}")
        for key in ("lstm_size", "heads", "decision_hz"):
            if key not in self.metadata:
                problems.append(f"missing metadata {key!r}")
        if problems:
            raise OnnxModelError(f"onnx policy {self.path} is not an exported policy of this project: "
                                 + "; ".join(problems) + f" (inputs: {list(inputs)}; outputs: {sorted(outputs)})")

    def run(self, observations: dict[str, np.ndarray], h: np.ndarray, c: np.ndarray, noise: np.ndarray):
        """One step for a batch: ``observations`` by part (``head_masks`` included), ``[B, ...]`` each;
        returns (action [B, 9] int64, log_prob [B, 9], value [B], h_out, c_out)."""
        feed = {name: np.ascontiguousarray(observations[name], dtype=np.float32) for name in INPUTS[:6]}
        feed.update(h=np.asarray(h, np.float32), c=np.asarray(c, np.float32), noise=np.asarray(noise, np.float32))
        return tuple(self.session.run(list(OUTPUTS), feed))


class OnnxPlayer:
    """An exported policy as a player: its own LSTM state, zeroed at every match; ``greedy`` decodes the most
    likely action (zero noise), else it samples with Gumbel noise from a generator seeded at ``reset``."""

    def __init__(self, policy: OnnxPolicy, greedy: bool = False):
        self.policy = policy
        self.greedy = greedy
        self.name = f"onnx:{policy.path.name}" + (":greedy" if greedy else "")
        self.rng = np.random.default_rng(0)
        self.h = np.zeros((1, policy.lstm_size), np.float32)
        self.c = np.zeros((1, policy.lstm_size), np.float32)

    def reset(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)
        self.h[:] = 0.0
        self.c[:] = 0.0

    @property
    def batch_key(self) -> int:
        return id(self.policy)

    @staticmethod
    def act_batch(players: list[OnnxPlayer], observations: list[dict]) -> list[np.ndarray]:
        """The actions of players of one model, in one session call (``league.players.act_all``); each
        keeps its own state and noise stream, so a player acts as it would alone."""
        obs = {name: np.stack([np.asarray(o[name]) for o in observations]) for name in INPUTS[:6]}
        noise = np.stack([p._noise() for p in players])
        h = np.concatenate([p.h for p in players])
        c = np.concatenate([p.c for p in players])
        action, _, _, h, c = players[0].policy.run(obs, h, c, noise)
        for j, player in enumerate(players):
            player.h, player.c = h[j:j + 1].copy(), c[j:j + 1].copy()
        return [a.astype(np.int64) for a in action]

    def _noise(self) -> np.ndarray:
        if self.greedy:
            return np.zeros(NOISE_SHAPE, np.float32)
        return self.rng.gumbel(size=NOISE_SHAPE).astype(np.float32)

    def act(self, observation: dict) -> np.ndarray:
        return self.act_batch([self], [observation])[0]
