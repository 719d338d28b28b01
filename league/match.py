"""Every match of the project is played here: what to play, how it ended, and the runner.

    from league.match import play_matches
    from league.players import make_player_factory
    results = play_matches(make_player_factory("bt_hard"), make_player_factory("bt_easy"),
                           seeds=range(40), lanes=8, map_size=(400.0, 200.0), max_steps=1200)
    results.wins, results.draws, results.losses, results.outcomes[0]

The words, here and in every caller: a match has two **players**, A (the first
given: the learner, the player measured) and B (its opponent). Each drives one
**agent** of the arena, ``player_0`` or ``player_1`` (its spawn slot);
``side_a`` is the agent index player A drives. A match ends in one
**outcome**, always from player A's side: ``WIN`` (1), ``DRAW`` (0: the
timeout, or both died at once) or ``LOSS`` (-1); the league store's score is
``MatchOutcome.score_a`` (1, 0.5, 0).

* :class:`MatchSpec`: one match to play (seed, spawn region, side, more reset options).
* :class:`MatchOutcome`: one match played; :class:`MatchResults`: many, with totals.
* :func:`nsrl_agents`: the one place that decides which agents get the arena's
  NSRL rules: the learned players' (policies, ONNX models, people, the learner
  itself), and the scripted ones' (BT levels, random) only with ``opponent_nsrl``.
* :func:`depth_agents`: the agents whose depth image the arena renders: those of the players that look
  at it (not a BT level, not random), or every agent when the match is recorded.
* :class:`MatchLanes`: matches side by side, one arena each, with the players
  acting in one batch across lanes (policy players of one network in one
  forward pass). The training env (``league.train.match_env.MatchEnv``) drives
  it with the learner's actions from outside.
* :func:`play_matches`: a list of matches through the lanes: evaluation
  (``league.evaluate``), the curriculum's evaluation rounds, the BT
  calibration, the experiments' scenarios, ``league.watch``.
* :class:`Match`: one match a decision at a time (``league.play``, a person
  against an agent).

Players are reset at every match with seeds drawn from the match's seed
(:func:`player_seed`), so results are a function of the players, the specs and
the arena config (and, for policy players, who sample from one stream per
network, of ``lanes``). ``replays=DIR`` saves every match's replay
(``league.replay``, ``docs/replays.md``) as ``match_<index>_seed_<seed>.npz``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from envs import AGENTS, ArenaConfig, make_config
from envs import spaces as sp
from envs.layout import SHOT_PART
from envs.parallel_env import ArenaParallelEnv, build_map
from league.players import Player, PlayerFactory, act_all

A, B = 0, 1  # player A (the learner, the player measured) and player B (its opponent)
WIN, DRAW, LOSS = 1, 0, -1  # a match's outcome, from player A's side


@dataclass(frozen=True)
class MatchSpec:
    """One match to play."""

    seed: int  # the arena's reset seed; the players' seeds derive from it (player_seed)
    region: int | None = None  # spawn region 0-7; None: the arena config's (random when it has none)
    side_a: int = 0  # the agent player A drives: 0 (player_0) or 1 (player_1)
    options: dict = field(default_factory=dict)  # more reset options: spawn, spawn_distance, intel_ping_s, ...


@dataclass(frozen=True)
class MatchOutcome:
    """One match played; pairs are (player A, player B)."""

    index: int  # the match's place in the list played
    seed: int
    region: int  # the spawn region it was played in
    players: tuple[str, str]  # names
    side_a: int  # the agent player A drove
    outcome: int  # WIN, DRAW or LOSS of player A
    length: int  # decisions played
    shots: tuple[int, int]  # rounds fired
    hits: tuple[int, int]  # rounds that hit the other

    @property
    def score_a(self) -> float:
        """Player A's score as the league store takes it: 1 win, 0.5 draw, 0 loss."""
        return (self.outcome + 1) / 2


def outcome_of(winner_agent: int, side_a: int) -> int:
    """Player A's outcome from the arena's winner (an agent index, -1: none)."""
    return DRAW if winner_agent < 0 else (WIN if winner_agent == side_a else LOSS)


@dataclass(frozen=True)
class MatchResults:
    """Every match's outcome and the totals, from player A's side."""

    outcomes: tuple[MatchOutcome, ...] = field(default_factory=tuple)

    def _count(self, outcome: int) -> int:
        return sum(r.outcome == outcome for r in self.outcomes)

    @property
    def wins(self) -> int:
        return self._count(WIN)

    @property
    def losses(self) -> int:
        return self._count(LOSS)

    @property
    def draws(self) -> int:
        return self._count(DRAW)

    @property
    def matches(self) -> int:
        return len(self.outcomes)

    @property
    def win_rate(self) -> float:
        return self.wins / max(self.matches, 1)

    @property
    def loss_rate(self) -> float:
        return self.losses / max(self.matches, 1)

    def wilson_interval(self, z: float = 1.959964) -> tuple[float, float]:
        """The Wilson score interval of the win rate (95% by default)."""
        from league.figures import wilson_interval

        return wilson_interval(self.wins, self.matches, z)

    @property
    def shots(self) -> tuple[int, int]:
        return (sum(r.shots[A] for r in self.outcomes), sum(r.shots[B] for r in self.outcomes))

    @property
    def hits(self) -> tuple[int, int]:
        return (sum(r.hits[A] for r in self.outcomes), sum(r.hits[B] for r in self.outcomes))

    @property
    def mean_length(self) -> float:
        return float(np.mean([r.length for r in self.outcomes])) if self.outcomes else 0.0

    def wins_by_region(self) -> dict[int, tuple[int, int, int]]:
        """Region -> (wins, draws, losses) of player A."""
        out: dict[int, list[int]] = {}
        for r in self.outcomes:
            out.setdefault(r.region, [0, 0, 0])[1 - r.outcome] += 1
        return {k: tuple(v) for k, v in sorted(out.items())}

    def summary(self) -> str:
        names = self.outcomes[0].players if self.outcomes else ("A", "B")
        return (f"{names[0]} vs {names[1]}: {self.matches} matches, {self.wins} wins, {self.draws} draws, "
                f"{self.losses} losses ({100 * self.win_rate:.0f}% won); mean length {self.mean_length:.0f} steps; "
                f"shots {self.shots}, hits {self.hits}")


def player_seed(match_seed: int, player: int) -> int:
    """The seed a player is reset with in a match: independent of the other player's and the env's."""
    return int(np.random.SeedSequence([int(match_seed), 1 + player]).generate_state(1)[0])


def is_learned(player: Player | None) -> bool:
    """Whether a player plays the learner's game: a policy, an ONNX model, a person, or the learner
    itself (None: acted from outside the runner). Scripted players (BT levels, random) declare
    ``learned = False``."""
    return player is None or getattr(player, "learned", True)


def nsrl_agents(players: tuple[Player | None, Player | None], side_a: int, opponent_nsrl: bool) -> list[str]:
    """The agents the arena's NSRL rules (navmesh, shooting rule; when the arena has them on) apply to:
    every learned player's, and the scripted players' only with ``opponent_nsrl`` (``league.opponent_nsrl``):
    false lets a BT play the same whether or not the learner has the rules."""
    agents = (AGENTS[side_a], AGENTS[1 - side_a])
    return [agents[k] for k in (A, B) if opponent_nsrl or is_learned(players[k])]


def reads_depth(player: Player | None) -> bool:
    """Whether a player looks at the depth image (None, the learner acted from outside, does). A BT level and
    the random player declare ``reads_depth = False``: the arena then skips its depth image, two thirds of
    an agent's perception."""
    return player is None or getattr(player, "reads_depth", True)


def depth_agents(players: tuple[Player | None, Player | None], side_a: int, everyone: bool = False) -> list[str]:
    """The agents whose depth image the arena renders: those of the players that read it, or with
    ``everyone`` (a recorded match: a replay shows both views) both."""
    agents = (AGENTS[side_a], AGENTS[1 - side_a])
    return [agents[k] for k in (A, B) if everyone or reads_depth(players[k])]


def schedule(seeds: Iterable[int], regions: Sequence[int] = tuple(range(8)), swap_sides: bool = True,
             options: dict | None = None) -> list[MatchSpec]:
    """One match per seed, region ``regions[i % len(regions)]``; with ``swap_sides`` player A takes
    ``player_0`` and ``player_1`` in turn, flipped from one round of the regions to the next when there
    is an even number of them, so every region is played from both sides."""
    regions = tuple(int(r) for r in regions)
    if not regions:
        raise ValueError("play_matches: regions is empty; give at least one spawn region 0..7")
    specs = []
    for index, seed in enumerate(seeds):
        flip = index // len(regions) if len(regions) % 2 == 0 else 0
        side_a = (index + flip) % 2 if swap_sides else 0
        specs.append(MatchSpec(int(seed), regions[index % len(regions)], side_a, dict(options or {})))
    return specs


@dataclass
class _InPlay:
    """The match a lane is playing."""

    index: int
    spec: MatchSpec
    players: tuple  # (player A, player B); None: acted from outside
    names: tuple[str, str]
    agents: tuple[str, str]  # the agent of player A, of player B
    arena: ArenaParallelEnv
    options: dict  # the reset options it was played with
    region: int
    shots: list = field(default_factory=lambda: [0, 0])
    hits: list = field(default_factory=lambda: [0, 0])
    recorder: object = None  # league.replay.ReplayRecorder, when replays are kept
    outcome: MatchOutcome | None = None  # once over
    order: np.ndarray = field(init=False)  # the agents' indices, player A's first: their rows in the core's arrays
    _observations: dict | None = None  # built from the arena's arrays when first asked for, once a step
    _infos: dict | None = None

    def __post_init__(self):
        self.order = np.array([AGENTS.index(agent) for agent in self.agents])

    @property
    def observations(self) -> dict:
        """The last observation of each agent (``ArenaParallelEnv.observations``)."""
        if self._observations is None:
            self._observations = self.arena.observations()
        return self._observations

    @property
    def infos(self) -> dict:
        """The last step's infos of each agent (``ArenaParallelEnv.infos``)."""
        if self._infos is None:
            self._infos = self.arena.infos()
        return self._infos

    def stepped(self) -> None:
        """The arena has stepped: what was built from its arrays is stale."""
        self._observations = self._infos = None


class MatchLanes:
    """``lanes`` arenas of one config (one map), each playing one match at a time.

    ``start`` a match in a lane, ``act`` for the actions of the players the lanes hold (one batch across
    lanes), ``step`` a lane with both players' actions; a lane whose match is over has its ``outcome``
    (and, with ``replays``, its replay saved). Who gets the NSRL rules is :func:`nsrl_agents`'s call, whose
    depth image is rendered :func:`depth_agents`' (every agent's with ``replays`` or ``every_depth``)."""

    def __init__(self, arena: ArenaConfig | Sequence[ArenaParallelEnv], lanes: int = 1, opponent_nsrl: bool = True,
                 replays: str | Path | None = None, every_depth: bool = False):
        if isinstance(arena, ArenaConfig):
            arena_map = build_map(arena)
            self.arenas = [ArenaParallelEnv(arena, arena_map=arena_map) for _ in range(lanes)]
        else:  # arenas of the caller's (league.play keeps its own)
            self.arenas = list(arena)
        self.opponent_nsrl = opponent_nsrl
        self.replays = None if replays is None else Path(replays)
        self.every_depth = every_depth or replays is not None
        self.playing: list[_InPlay | None] = [None] * len(self.arenas)

    def __len__(self) -> int:
        return len(self.arenas)

    def start(self, lane: int, spec: MatchSpec, players: tuple, names: tuple[str, str], index: int = 0) -> None:
        """Reset lane ``lane`` to a new match: the players (``None``: acted from outside, the learner) with
        their seeds, the arena with the spec's seed, region, options and the NSRL agents."""
        for option, decides in (("nsrl_agents", "league.match.nsrl_agents's to decide: pass opponent_nsrl instead"),
                                ("depth_agents", "league.match.depth_agents' to decide, from the players")):
            if option in spec.options:
                raise ValueError(f"a match's reset options name {option}; it is {decides}")
        arena = self.arenas[lane]
        for k, player in enumerate(players):
            if player is None:
                continue
            if hasattr(player, "play_in"):
                player.play_in(arena.config)
            player.reset(player_seed(spec.seed, k))
        options = {**spec.options, "nsrl_agents": nsrl_agents(players, spec.side_a, self.opponent_nsrl),
                   "depth_agents": depth_agents(players, spec.side_a, self.every_depth)}
        if spec.region is not None:
            options["region"] = spec.region
        arena.reset(seed=spec.seed, options=options)
        agents = (AGENTS[spec.side_a], AGENTS[1 - spec.side_a])
        playing = _InPlay(index, spec, tuple(players), tuple(names), agents, arena, options, arena.core.region)
        if self.replays is not None:
            from league.replay import ReplayRecorder

            by_agent = names if spec.side_a == 0 else names[::-1]
            playing.recorder = ReplayRecorder(arena, spec.seed, options, tuple(by_agent), index)
        self.playing[lane] = playing

    def observation(self, lane: int, player: int) -> dict:
        """The last observation of a player (A or B) of the lane's match."""
        playing = self.playing[lane]
        return playing.observations[playing.agents[player]]

    def act(self, lanes: Sequence[int] | None = None) -> np.ndarray:
        """The actions of the players the lanes hold, ``[lanes, 2 (A, B), heads]`` (zeros for a player acted
        from outside, and in idle lanes): every player acts from its own observation, in one batch."""
        lanes = range(len(self)) if lanes is None else lanes
        out = np.zeros((len(self), 2, sp.NUM_HEADS), np.int64)
        who = [(lane, k) for lane in lanes if self.playing[lane] is not None and self.playing[lane].outcome is None
               for k in (A, B) if self.playing[lane].players[k] is not None]
        actions = act_all([self.playing[lane].players[k] for lane, k in who],
                          [self.observation(lane, k) for lane, k in who])
        for (lane, k), action in zip(who, actions):
            out[lane, k] = action
        return out

    def step(self, lane: int, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One decision of the lane's match, ``actions[A]`` and ``actions[B]``; returns the rounds each player
        fired and the rounds that hit, ``(2,)`` each, A's first. The arena steps on arrays
        (``ArenaParallelEnv.step_array``): the observations and infos by agent are built only when asked
        for (``observation``, ``infos``), and a runner reads what it needs from the core's arrays
        (``arenas[lane].core``, rows ``playing[lane].order``). When the match ends, the lane's ``outcome`` is set."""
        playing = self.playing[lane]
        arena = self.arenas[lane]
        by_agent = np.empty((len(AGENTS), sp.NUM_HEADS), np.int64)
        by_agent[playing.order] = actions
        arena.step_array(by_agent)
        playing.stepped()
        if playing.recorder is not None:
            players = playing.players if playing.spec.side_a == 0 else playing.players[::-1]
            playing.recorder.record(by_agent, players)
        core = arena.core
        fired, hits = core.n_shots[playing.order], np.zeros(2, np.int64)
        for k in np.flatnonzero(fired):
            hits[k] = (core.shots[playing.order[k], :fired[k], SHOT_PART] >= 0).sum()
            playing.shots[k] += int(fired[k])
            playing.hits[k] += int(hits[k])
        if not arena.agents:
            self._finish(lane)
        return fired, hits

    def infos(self, lane: int) -> dict:
        """The infos by agent of the lane's last reset or step (``ArenaParallelEnv.infos``)."""
        return self.playing[lane].infos

    def _finish(self, lane: int) -> None:
        playing = self.playing[lane]
        winner = self.arenas[lane].core.winner()
        winner_agent = -1 if winner is None else winner
        playing.outcome = MatchOutcome(
            index=playing.index, seed=playing.spec.seed, region=playing.region, players=playing.names,
            side_a=playing.spec.side_a, outcome=outcome_of(winner_agent, playing.spec.side_a),
            length=self.arenas[lane].core.step_count, shots=tuple(playing.shots), hits=tuple(playing.hits))
        if playing.recorder is not None and self.replays is not None:  # (a Match keeps its own)
            self.replays.mkdir(parents=True, exist_ok=True)
            playing.recorder.finish(None if winner_agent < 0 else winner_agent).save(
                self.replays / f"match_{playing.index:04d}_seed_{playing.spec.seed}.npz")
            playing.recorder = None

    def outcome(self, lane: int) -> MatchOutcome | None:
        """The outcome of the lane's match, once it is over."""
        playing = self.playing[lane]
        return None if playing is None else playing.outcome

    def close(self) -> None:
        for arena in self.arenas:
            arena.close()


# Called after every step of every match: (lanes, lane, the arena's infos by agent).
StepHook = Callable[[MatchLanes, int, dict], None]


def play_matches(make_a: PlayerFactory, make_b: PlayerFactory, seeds: Iterable[int] | None = None,
                 regions: Sequence[int] = tuple(range(8)), swap_sides: bool = True, *,
                 specs: Sequence[MatchSpec] | None = None, arena: ArenaConfig | None = None, lanes: int = 1,
                 opponent_nsrl: bool = True, reset_options: dict | None = None, replays: str | Path | None = None,
                 on_start: StepHook | None = None, on_step: StepHook | None = None,
                 **env_overrides) -> MatchResults:
    """Play every match, ``lanes`` side by side, between a player from each factory (fresh ones per lane).

    The matches are ``specs``, or one per seed of ``seeds`` (:func:`schedule`: ``regions`` in turn, sides
    swapped, ``reset_options`` for each). The arena is ``arena`` (an ``ArenaConfig``), or one built from
    ``env_overrides`` (``envs.parallel_env`` keywords such as ``map_size``, ``max_steps``).
    ``opponent_nsrl``: whether scripted players get the arena's NSRL rules (:func:`nsrl_agents`).
    ``on_start`` and ``on_step``: called after a match's reset and after each of its steps, with the lanes,
    the lane and the infos by agent (the experiments' scenarios record positions and rounds with them).
    Returns every match's outcome, in the order of the specs."""
    if specs is None:
        if seeds is None:
            raise ValueError("play_matches: give seeds or specs")
        specs = schedule(seeds, regions, swap_sides, reset_options)
    if not specs:
        raise ValueError("play_matches: no matches to play")
    if arena is not None and env_overrides:
        raise ValueError(f"play_matches: pass arena or env overrides, not both (got {sorted(env_overrides)})")
    arena = make_config(arena, **env_overrides)
    pool = MatchLanes(arena, max(1, min(lanes, len(specs))), opponent_nsrl, replays)
    players = [(make_a(), make_b()) for _ in range(len(pool))]
    names = tuple(getattr(p, "name", type(p).__name__) for p in players[0])
    queue = iter(enumerate(specs))
    outcomes: list[MatchOutcome | None] = [None] * len(specs)

    def start(lane: int) -> bool:
        index, spec = next(queue, (-1, None))
        if spec is None:
            pool.playing[lane] = None
            return False
        pool.start(lane, spec, players[lane], names, index)
        if on_start is not None:
            on_start(pool, lane, pool.infos(lane))
        return True

    active = [lane for lane in range(len(pool)) if start(lane)]
    while active:
        actions = pool.act(active)
        for lane in active:
            pool.step(lane, actions[lane])
            if on_step is not None:
                on_step(pool, lane, pool.infos(lane))
            done = pool.outcome(lane)
            if done is not None:
                outcomes[done.index] = done
                start(lane)
        active = [lane for lane in active if pool.playing[lane] is not None]
    pool.close()
    return MatchResults(tuple(outcomes))


class Match:
    """One match in play, a decision at a time (``league.play``: every tenth of a second, a person as one
    of the players): one lane of :class:`MatchLanes`. Made, it resets the players and the arena; ``step``
    plays one decision; once ``over``, ``outcome`` gives its MatchOutcome and, with ``record_replay``,
    ``replay`` its Replay so far."""

    def __init__(self, env: ArenaParallelEnv, players: tuple, names: tuple[str, str], spec: MatchSpec,
                 index: int = 0, opponent_nsrl: bool = True, record_replay: bool = False):
        self.lanes = MatchLanes([env], opponent_nsrl=opponent_nsrl, every_depth=record_replay)
        self.env = env
        self.lanes.start(0, spec, players, names, index)
        self.spec, self.names = spec, tuple(names)
        self.seed, self.region = spec.seed, self.playing.region
        if record_replay:
            from league.replay import ReplayRecorder

            by_agent = names if spec.side_a == 0 else names[::-1]
            self.playing.recorder = ReplayRecorder(self.env, spec.seed, self.playing.options, tuple(by_agent), index)

    @property
    def playing(self) -> _InPlay:
        return self.lanes.playing[0]

    @property
    def agents(self) -> tuple[str, str]:
        """The agent of player A, of player B."""
        return self.playing.agents

    @property
    def over(self) -> bool:
        return self.playing.outcome is not None

    def step(self) -> dict:
        """One decision of both players; returns the actions by agent."""
        actions = self.lanes.act()[0]
        self.lanes.step(0, actions)
        return {self.agents[k]: actions[k] for k in (A, B)}

    @property
    def outcome(self) -> MatchOutcome | None:
        return self.playing.outcome

    @property
    def shots(self) -> list[int]:
        """Rounds fired so far by player A, by player B."""
        return self.playing.shots

    @property
    def hits(self) -> list[int]:
        """Rounds that hit the other so far, by player A, by player B."""
        return self.playing.hits

    def replay(self):
        """The match's Replay so far (an unfinished one reads as a draw: its caller says otherwise)."""
        winner_agent = int(self.playing.infos[AGENTS[0]]["winner"])
        return self.playing.recorder.finish(None if winner_agent < 0 else winner_agent)
