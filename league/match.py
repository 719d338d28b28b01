"""The match runner: N matches between two players, for tests, evaluation and the league.

    from league.match import play_matches
    from league.players import make_player_factory
    results = play_matches(make_player_factory("bt_hard"), make_player_factory("bt_easy"),
                           seeds=range(40), regions=range(8), map_size=(400.0, 200.0), max_steps=1200)
    results.wins, results.draws, results.losses, results.records[0]

Match ``i`` is played with ``seeds[i]`` in region ``regions[i % len(regions)]``;
with ``swap_sides`` player A is ``player_0`` in even matches and ``player_1``
in odd ones, flipped every other round of the regions (when there is an even
number of them), so every region is played from both sides. The players are
reset at every match with seeds drawn from the match's seed, so the results
are a pure function of the factories, seeds, regions and arena config.
``replays=DIR`` saves every match's replay there (``league.replay``,
``docs/replays.md``) as ``match_<index>_seed_<seed>.npz``.

``Match`` is one match a decision at a time: ``play_matches`` plays each
through at once, ``league.play`` one decision every tenth of a second with a
person as one of the players.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from envs import AGENTS, ArenaParallelEnv, parallel_env
from league.players import PlayerFactory

A, B = 0, 1  # player A (the first factory) and player B
DRAW = -1


@dataclass(frozen=True)
class MatchRecord:
    """One match; pairs are (player A, player B)."""

    index: int
    seed: int
    region: int
    players: tuple[str, str]  # names
    side_a: int  # player A's spawn slot: agent 0 (player_0) or 1 (player_1)
    winner: int  # A (0), B (1) or DRAW (-1: timeout, or both died at once)
    length: int  # decisions played
    shots: tuple[int, int]  # rounds fired
    hits: tuple[int, int]  # rounds that hit the other

    @property
    def score_a(self) -> float:
        """Player A's score as the league store takes it: 1 win, 0.5 draw, 0 loss."""
        return 1.0 if self.winner == A else (0.5 if self.winner == DRAW else 0.0)


@dataclass(frozen=True)
class MatchResults:
    """Every match's record and the totals, from player A's side."""

    records: tuple[MatchRecord, ...] = field(default_factory=tuple)

    @property
    def wins(self) -> int:
        return sum(r.winner == A for r in self.records)

    @property
    def losses(self) -> int:
        return sum(r.winner == B for r in self.records)

    @property
    def draws(self) -> int:
        return sum(r.winner == DRAW for r in self.records)

    @property
    def matches(self) -> int:
        return len(self.records)

    @property
    def win_rate(self) -> float:
        return self.wins / max(self.matches, 1)

    @property
    def loss_rate(self) -> float:
        return self.losses / max(self.matches, 1)

    @property
    def shots(self) -> tuple[int, int]:
        return (sum(r.shots[A] for r in self.records), sum(r.shots[B] for r in self.records))

    @property
    def hits(self) -> tuple[int, int]:
        return (sum(r.hits[A] for r in self.records), sum(r.hits[B] for r in self.records))

    @property
    def mean_length(self) -> float:
        return float(np.mean([r.length for r in self.records])) if self.records else 0.0

    def wins_by_region(self) -> dict[int, tuple[int, int, int]]:
        """Region -> (wins, draws, losses) of player A."""
        out: dict[int, list[int]] = {}
        for r in self.records:
            row = out.setdefault(r.region, [0, 0, 0])
            row[0 if r.winner == A else (2 if r.winner == B else 1)] += 1
        return {k: tuple(v) for k, v in sorted(out.items())}

    def summary(self) -> str:
        names = self.records[0].players if self.records else ("A", "B")
        return (f"{names[0]} vs {names[1]}: {self.matches} matches, {self.wins} wins, {self.draws} draws, "
                f"{self.losses} losses ({100 * self.win_rate:.0f}% won); mean length {self.mean_length:.0f} steps; "
                f"shots {self.shots}, hits {self.hits}")


def player_seed(match_seed: int, player: int) -> int:
    """The seed a player is reset with in a match: independent of the other player's and the env's."""
    return int(np.random.SeedSequence([int(match_seed), 1 + player]).generate_state(1)[0])


def play_matches(make_a: PlayerFactory, make_b: PlayerFactory, seeds: Iterable[int],
                 regions: Sequence[int] = tuple(range(8)), swap_sides: bool = True,
                 env: ArenaParallelEnv | None = None, reset_options: dict | None = None,
                 replays: str | Path | None = None, **env_overrides) -> MatchResults:
    """Play one match per seed between a player from each factory.

    ``env`` reuses an arena (its config and map); otherwise one is built from
    ``env_overrides`` (``envs.parallel_env`` keywords such as ``map_size``,
    ``max_steps``). ``reset_options``: more of the arena's reset options for
    every match (``nsrl_agents``, ...; the region is the match's own).
    ``replays``: a directory to save each match's replay in.
    Returns every match's record and the totals."""
    regions = tuple(int(r) for r in regions)
    if not regions:
        raise ValueError("play_matches: regions is empty; give at least one spawn region 0..7")
    if env is not None and env_overrides:
        raise ValueError(f"play_matches: pass env or env overrides, not both (got {sorted(env_overrides)})")
    env = env if env is not None else parallel_env(**env_overrides)
    players = (make_a(), make_b())
    names = tuple(getattr(p, "name", type(p).__name__) for p in players)
    records = []
    for index, seed in enumerate(seeds):
        region = regions[index % len(regions)]
        # Sides alternate, and flip from one round of the regions to the next when there is an even
        # number of them: every region is played from both sides.
        flip = index // len(regions) if len(regions) % 2 == 0 else 0
        side_a = (index + flip) % 2 if swap_sides else 0
        replay = None if replays is None else Path(replays) / f"match_{index:04d}_seed_{int(seed)}.npz"
        records.append(_play_one(env, players, names, index, int(seed), region, side_a, reset_options or {}, replay))
    return MatchResults(tuple(records))


def _play_one(env: ArenaParallelEnv, players, names, index: int, seed: int, region: int,
              side_a: int, options: dict, replay: Path | None = None) -> MatchRecord:
    match = Match(env, players, names, index, seed, region, side_a, options, record_replay=replay is not None)
    while not match.over:
        match.step()
    if replay is not None:
        match.replay().save(replay)
    return match.record()


class Match:
    """One match in play, a decision at a time: the runner plays it through at once, ``league.play``
    one decision every tenth of a second, with a person as one of the players.

    Made, it resets the players and the arena; ``step`` plays one decision; once ``over``, ``record``
    gives its MatchRecord and (with ``record_replay``) ``replay`` its Replay."""

    def __init__(self, env: ArenaParallelEnv, players, names, index: int, seed: int, region: int, side_a: int,
                 options: dict | None = None, record_replay: bool = False):
        self.env, self.players, self.names = env, players, tuple(names)
        self.index, self.seed, self.region, self.side_a = index, seed, region, side_a
        self.agents = (AGENTS[side_a], AGENTS[1 - side_a])  # the agent of player A, of player B
        for k, player in enumerate(players):
            player.reset(player_seed(seed, k))
        options = {**(options or {}), "region": region}  # more reset options (nsrl_agents, ...), its region
        self.obs, self.infos = env.reset(seed=seed, options=options)
        order = (A, B) if side_a == 0 else (B, A)  # the players by agent
        self._by_agent = tuple(players[k] for k in order)
        self.recorder = None
        if record_replay:
            from league.replay import ReplayRecorder

            self.recorder = ReplayRecorder(env, seed, options, tuple(self.names[k] for k in order), index)
        self.shots, self.hits = [0, 0], [0, 0]

    @property
    def over(self) -> bool:
        return not self.env.agents

    def step(self) -> dict:
        """One decision of both players; returns the actions by agent."""
        env = self.env
        actions = {self.agents[k]: self.players[k].act(self.obs[self.agents[k]]) for k in (A, B)}
        self.obs, _, _, _, self.infos = env.step(actions)
        if self.recorder is not None:
            self.recorder.record(np.stack([actions[agent] for agent in AGENTS]), self._by_agent)
        for k in (A, B):
            info = self.infos[self.agents[k]]
            self.shots[k] += info["num_shots"]
            self.hits[k] += int(info["hits"].sum())
        return actions

    @property
    def winner(self) -> int:
        """A, B or DRAW (a timeout, or both died at once), once the match is over."""
        winner_agent = self.infos[AGENTS[0]]["winner"]
        return DRAW if winner_agent < 0 else (A if AGENTS[winner_agent] == self.agents[A] else B)

    def record(self) -> MatchRecord:
        return MatchRecord(index=self.index, seed=self.seed, region=self.region, players=self.names,
                           side_a=self.side_a, winner=self.winner, length=self.env.core.step_count,
                           shots=(self.shots[A], self.shots[B]), hits=(self.hits[A], self.hits[B]))

    def replay(self):
        """The match's Replay so far (an unfinished one reads as a draw: its caller says otherwise)."""
        winner_agent = int(self.infos[AGENTS[0]]["winner"])
        return self.recorder.finish(None if winner_agent < 0 else winner_agent)
