"""What a run reports: finished matches, tensorboard scalars, the console.

:func:`finished_matches` reads the matches that ended in a collected batch
(one :class:`TrainingMatch` each, from the learner's seat). :class:`TrainingLog`
writes every update's scalars to tensorboard at ``step = frames`` and keeps
the console informed: a live bar on a terminal, and a summary line every
``logger.console_every`` updates (the rolling return, the win rate by
opponent kind, the learner's Elo in a league run), as ``mlagents-learn``
prints its own. On resume it reopens the same tensorboard directory with
``purge_step`` at the checkpoint's frames: events a killed run wrote after
its last checkpoint are hidden, so no step is counted twice; the log is
flushed before every checkpoint, so none before it is lost.
"""

from __future__ import annotations

import collections
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tensordict import TensorDictBase
from torch.utils.tensorboard import SummaryWriter

from envs.sim import REWARD_TERMS
from league.train.match_env import LEARNER
from league.matchmaking import OPPONENT_KINDS
from league.train.ppo import UpdateStats

log = logging.getLogger(__name__)
WINDOW = 100  # matches per opponent kind behind each rate, and behind the rolling return
ELO_TAG = "league/elo_learner"  # the league's scalar (league.manager) that the summary line shows


@dataclass(frozen=True)
class TrainingMatch:
    """One finished training match, from the learner's seat (seat 0)."""

    opponent_kind: int  # index into OPPONENT_KINDS
    opponent_id: int
    region: int
    learner_slot: int  # 0: the learner was player_0, 1: player_1
    seed: int  # the arena's reset seed
    steps: int
    outcome: int  # the learner's: league.match.WIN (1), DRAW (0) or LOSS (-1)
    episode_return: float
    reward_terms: tuple[float, ...]  # REWARD_TERMS order, summed over the match
    shots: int
    hits: int
    navmesh_steps: int  # steps whose path_type asked for a navmesh path
    policy_version: int | None = None  # the learner's update count whose weights acted the match's last step

    @property
    def score(self) -> float:
        """The learner's score as the league store takes it: 1 win, 0.5 draw, 0 loss."""
        return (self.outcome + 1) / 2


def finished_matches(data: TensorDictBase, version: int | None = None, version_offset: int = 0) -> list[TrainingMatch]:
    """Every match that ended in this batch ``[lanes, time]``, with the policy version that played it:
    ``version_offset`` plus the collector's ``"policy_version"`` tag of its last frame (the updates its
    worker had received), or ``version`` where the batch has no tag (collection in the learner process)."""
    nxt = data.get("next")
    ended = nxt.get("done").squeeze(-1)
    if not ended.any():
        return []
    tags = data.get("policy_version", None)
    versions = ([version] * int(ended.sum()) if tags is None
                else (version_offset + tags.reshape(ended.shape)[ended]).tolist())
    final = nxt[ended]
    seat = final.get("player")[:, LEARNER]
    facts = {name: final.get(name).squeeze(-1).tolist()
             for name in ("opponent_kind", "opponent_id", "region", "learner_slot", "seed", "match_steps",
                          "outcome")}
    terms = seat.get("episode_terms").tolist()
    columns = {name: seat.get(name).squeeze(-1).tolist()
               for name in ("episode_return", "episode_shots", "episode_hits", "episode_navmesh")}
    return [TrainingMatch(opponent_kind=facts["opponent_kind"][i], opponent_id=facts["opponent_id"][i],
                        region=facts["region"][i], learner_slot=facts["learner_slot"][i], seed=facts["seed"][i],
                        steps=facts["match_steps"][i], outcome=facts["outcome"][i],
                        episode_return=columns["episode_return"][i], reward_terms=tuple(terms[i]),
                        shots=int(columns["episode_shots"][i]), hits=int(columns["episode_hits"][i]),
                        navmesh_steps=int(columns["episode_navmesh"][i]),
                        policy_version=None if versions[i] is None else int(versions[i]))
            for i in range(len(terms))]


@dataclass(frozen=True)
class Speed:
    """Frames (env steps) per second of one update's phases."""

    collect: float
    learn: float
    total: float


class TrainingLog:
    """Tensorboard scalars and console progress of a run."""

    def __init__(self, run_dir: Path, total_frames: int, tensorboard: bool, progress_bar: bool,
                 console_every: int, purge_step: int | None = None, start_frames: int = 0):
        self.writer = SummaryWriter(str(run_dir / "tensorboard"), purge_step=purge_step) if tensorboard else None
        self.console_every = console_every
        self.recent: dict[int, collections.deque] = {k: collections.deque(maxlen=WINDOW)
                                                     for k in range(len(OPPONENT_KINDS))}
        self.returns: collections.deque = collections.deque(maxlen=WINDOW)  # the last matches' returns
        self.elo: float | None = None  # the learner's latest rating, in a league run
        self.hparams: dict | None = None  # set by describe(); written at close against the final win rates
        self.frames = start_frames
        self.bar = None
        from rich import get_console

        if progress_bar and get_console().is_terminal:  # the console that league.cli.live_console logs above
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("[bold]train"), BarColumn(), TextColumn("{task.completed:,}/{task.total:,} "
                                "frames"), TextColumn("{task.fields[fps]:,.0f} frames/s"),
                                TextColumn("{task.fields[wins]}"), TimeRemainingColumn(), transient=False)
            self.task = self.bar.add_task("train", total=total_frames, completed=start_frames, fps=0.0, wins="")
            self.bar.start()

    def describe(self, config) -> None:
        """The run's config (a ``TrainConfig``) as tensorboard text, and its main hyperparameters for the
        hparams plugin, written at close with the final win rates as metrics."""
        from omegaconf import OmegaConf

        if self.writer is None:
            return
        text = OmegaConf.to_yaml(OmegaConf.structured(config))
        self.writer.add_text("config", "    " + text.replace("\n", "\n    "), 0)  # indented: markdown's code block
        plain = OmegaConf.to_container(OmegaConf.structured(config))
        self.hparams = {"experiment": config.experiment, "scale": config.scale, "seed": config.seed,
                        "league.source": config.league.source, "env.max_steps": config.env.max_steps,
                        "env.map_size": str(list(config.env.map_size)), "model.lstm_size": config.model.lstm_size}
        for group in ("algo", "collector"):
            self.hparams |= {f"{group}.{k}": v for k, v in plain[group].items()
                             if isinstance(v, (int, float, str, bool))}

    def _write_hparams(self, frames: int) -> None:
        """The hparams plugin's record of this run: its hyperparameters against its final win rates."""
        from torch.utils.tensorboard.summary import hparams

        metrics = {f"hparams/win_rate_{OPPONENT_KINDS[k]}": float(np.mean([m.outcome == 1 for m in w]))
                   for k, w in self.recent.items() if w}
        if self.elo is not None:
            metrics["hparams/elo_learner"] = self.elo
        if not metrics:
            return
        for summary in hparams(self.hparams, metrics):
            self.writer._get_file_writer().add_summary(summary)
        for tag, value in metrics.items():
            self.writer.add_scalar(tag, value, frames)

    def scalar(self, name: str, value: float, step: int) -> None:
        if name == ELO_TAG:
            self.elo = value
        if self.writer is not None and np.isfinite(value):
            self.writer.add_scalar(name, value, step)

    def update(self, frames: int, updates: int, stats: UpdateStats, speed: Speed,
               matches: list[TrainingMatch]) -> None:
        """Everything about one update, at step ``frames`` (the frames collected so far)."""
        self.frames = frames
        for name in ("loss_objective", "loss_critic", "loss_entropy", "kl_approx", "clip_fraction",
                     "explained_variance", "grad_norm", "learning_rate"):
            self.scalar(f"loss/{name}", getattr(stats, name), frames)
        self.scalar("entropy/total", stats.entropy, frames)
        for head, value in stats.head_entropy.items():
            self.scalar(f"entropy/{head}", value, frames)
        for head, value in stats.head_entropy_normalized.items():  # H / log(legal values), where it had a choice
            self.scalar(f"entropy_normalized/{head}", value, frames)
        self.scalar("loss/return_std", stats.return_std, frames)  # the rewards' divisor (algo.normalize_returns)
        for phase in ("collect", "learn", "total"):
            self.scalar(f"speed/frames_per_s_{phase}", getattr(speed, phase), frames)
        self.scalar("speed/learner_samples", stats.samples, frames)
        self.scalar("progress/updates", updates, frames)
        self._matches(matches, frames)
        self._console(frames, updates, stats, speed)

    def _matches(self, matches: list[TrainingMatch], frames: int) -> None:
        for record in matches:
            self.recent[record.opponent_kind].append(record)
            self.returns.append(record.episode_return)
        if not matches:
            return
        self.scalar("episode/return", float(np.mean([m.episode_return for m in matches])), frames)
        self.scalar("episode/length", float(np.mean([m.steps for m in matches])), frames)
        terms = np.mean([m.reward_terms for m in matches], axis=0)
        for name, value in zip(REWARD_TERMS, terms):
            self.scalar(f"episode/reward_{name}", float(value), frames)
        shots = sum(m.shots for m in matches)
        self.scalar("behaviour/shots_per_match", shots / len(matches), frames)
        if shots:
            self.scalar("behaviour/hit_rate", sum(m.hits for m in matches) / shots, frames)
        self.scalar("behaviour/navmesh_use", sum(m.navmesh_steps for m in matches) / sum(m.steps for m in matches),
                    frames)
        for kind, window in self.recent.items():
            if window and any(m.opponent_kind == kind for m in matches):
                outcomes = np.array([m.outcome for m in window])
                name = OPPONENT_KINDS[kind]
                self.scalar(f"result/win_rate_{name}", float((outcomes == 1).mean()), frames)
                self.scalar(f"result/draw_rate_{name}", float((outcomes == 0).mean()), frames)
                self.scalar(f"result/loss_rate_{name}", float((outcomes == -1).mean()), frames)

    def win_rates(self) -> str:
        """``mirror 51% random 80%``: win rate over the recent matches of each opponent kind played."""
        return " ".join(f"{OPPONENT_KINDS[k]} {100 * np.mean([m.outcome == 1 for m in w]):.0f}%"
                        for k, w in self.recent.items() if w)

    def summary(self, frames: int, updates: int, speed: Speed) -> str:
        """The console's line: ``update 20, 5,120 frames, 290 frames/s, return -3.12 (last 100 matches),
        wins: mirror 0% bt 45%, Elo 1034``."""
        line = f"update {updates}, {frames:,} frames, {speed.total:,.0f} frames/s"
        if not self.returns:
            return line + ", no match finished yet"
        line += (f", return {np.mean(self.returns):.2f} (last {len(self.returns)} matches), "
                 f"wins: {self.win_rates()}")
        return line + (f", Elo {self.elo:.0f}" if self.elo is not None else "")

    def _console(self, frames: int, updates: int, stats: UpdateStats, speed: Speed) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=frames, fps=speed.total, wins=self.win_rates())
        if updates % self.console_every == 0:
            log.info("%s; entropy %.2f, kl %.4f", self.summary(frames, updates, speed), stats.entropy,
                     stats.kl_approx)

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
        if self.writer is not None:
            if self.hparams is not None:
                self._write_hparams(self.frames)
            self.writer.close()
