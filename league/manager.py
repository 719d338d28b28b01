"""The league in the learner process: the pool, the match history, the curriculum and what tensorboard shows.

:func:`open_league` opens ``RUN_DIR/league.db`` (kept on resume), registers
the learner, the BT levels and the curriculum stages' opponents, and
publishes the league's first version for the collector workers
(``league.train.opponents.LeagueSource`` reads only published versions).
:class:`LeagueManager` gives ``train()`` its hooks:

``on_update(networks, counters)``
    a snapshot every few updates (saved and fsynced, then registered with the
    learner's online rating as its start, its path relative to the run
    directory), followed by its evaluation round against each BT level
    (``league.snapshot_eval_matches`` each, recorded as the snapshot's own
    matches, purpose ``eval``); in a curriculum, every ``league.eval_every``
    updates (more often in a run too short for ``league.min_evaluations``) an evaluation
    round of the current stage (its opponent and conditions), recorded with
    purpose ``eval``, which moves the stage up once its win rate reaches
    ``league.curriculum_threshold`` and down (never below the highest
    ``floor`` stage reached) when it is below
    ``league.curriculum_demote_below`` (``matchmaking.next_curriculum_stage``).
    The stage's index lives in the store (state ``curriculum_stage``), so it
    survives a resume.
``on_matches(matches)``
    every finished training match into the store with the policy version
    that played it, mirror matches included (the learner against itself:
    kept, not rated); then the league is published, while the workers wait
    for the next batch; returns the tensorboard scalars: the learner's online
    Elo, each new snapshot's fitted Elo, the opponent mix, the win rate per
    spawn region and the curriculum's level and evaluation win rate.

On a fresh run :func:`open_league` first plays the **calibration** matches
(``league.calibration_matches`` per pair of BT levels, purpose
``calibration``), so the fit rates the levels around the one anchored level
in this arena. On a resume it cuts the store back to the version published
with the checkpoint the run resumes from (``LeagueStore.cut_back``): the
matches, snapshots and evaluation rounds of the killed part of the run are
gone, so none is counted twice and no snapshot of a lost branch stays in
the pool; a snapshot whose file cannot be read is retired with a warning.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
from torch import nn

from league.elo import ANCHOR, BT_ANCHORS
from league.report import DB_NAME, fitted_ratings
from league.store import LeagueStore, Published
from league.match import WIN, MatchOutcome, MatchSpec, play_matches
from league.matchmaking import (LEARNER_NAME, NUM_REGIONS, OPPONENT_KINDS, RANDOM_OPPONENT, STAGE_KEY, curriculum_floor,
                                next_curriculum_stage, stage_level, stage_options, stage_overrides, stage_player)

if TYPE_CHECKING:
    from league.train.config import CurriculumStage
    from league.train.metrics import TrainingMatch

log = logging.getLogger("league.manager")
OLD_LEVEL_KEY = "curriculum_level"  # an older store's state: the fixed-BT curriculum's level name
MIX_WINDOW = 200  # recent training matches behind the opponent-mix scalars
REGION_WINDOW = 100  # recent matches per spawn region behind its win rate
EVAL_SEED = 104_729  # evaluation round seeds: seed + EVAL_SEED * updates, apart from the workers' seeds
SNAPSHOT_EVAL_SEED = 130_363  # a snapshot's evaluation round: seed + SNAPSHOT_EVAL_SEED * updates + level index
CALIBRATION_SEED = 7_368_787  # the calibration matches' seeds start at seed + CALIBRATION_SEED
LEAGUE_KINDS = ("mirror", "snapshot", "bt")  # the opponent kinds a league plays


# (the learner's networks, curriculum stage (league.train.config.CurriculumStage), matches, seed)
# -> that many evaluation matches of the stage, the learner as player A
Evaluator = Callable[[nn.Module, "CurriculumStage", int, int], list[MatchOutcome]]


def open_league(config, run_dir: Path, resume_at: int | None = None) -> LeagueStore:
    """The run's store with the learner, the BT levels and the curriculum stages' opponents registered, the
    curriculum's stage set (on a fresh run: its first), and a version published; points ``config.league.store``
    at it. A stage that overrides a level's knobs plays as a player of its own (``stage_player``).

    ``resume_at``: the update of the checkpoint a resumed run restarts from (0: none); the store is cut back
    to the version published then. Then the BT levels are calibrated (once per run), and snapshots whose
    files cannot be read are retired."""
    path = run_dir / DB_NAME
    config.league.store = str(path.resolve())
    store = LeagueStore(path)
    if resume_at is not None:
        cut_back(store, resume_at)
    if store.player(LEARNER_NAME) is None:
        store.add_player(LEARNER_NAME, "learner", meta={"experiment": config.experiment})
    calibrated = config.league.calibration_matches > 0
    for name, rating in BT_ANCHORS.items():
        if store.player(name) is not None:  # registered before (an older store's anchors): kept as they are
            continue
        if not calibrated or name == ANCHOR[0]:
            store.add_player(name, "bt", anchored_rating=ANCHOR[1] if calibrated else rating)
        else:  # rated by the fit from the calibration matches; online, it starts at its old anchor
            store.add_player(name, "bt", rating=rating, meta={"level": name, "calibrated": True})
    if calibrated:
        g = config.league
        calibrate(store, config.env, g.calibration_matches, config.seed + CALIBRATION_SEED, g.opponent_nsrl,
                  None if g.calibration_cache is None else Path(g.calibration_cache).expanduser())
    retire_unreadable_snapshots(store)
    stages = config.league.curriculum
    for stage in stages:
        name, kind = stage_player(stage)
        if store.player(name) is None:  # an anchored level, or registered before: kept as it is
            meta = {} if stage.opponent == RANDOM_OPPONENT else {"level": stage.opponent, **stage_overrides(stage)}
            store.add_player(name, kind, meta=meta)
    if stages:
        store.set_state(STAGE_KEY, _stored_stage(store, stages, path))
    last = store.published()
    store.publish(last.update if last else 0, **_facts(store, stages))
    return store


def cut_back(store: LeagueStore, update: int) -> None:
    """Back to the version published at ``update`` (that of the checkpoint a run resumes from; 0: before
    any checkpoint, the league as first published), deleting the files of the snapshots taken after it."""
    mark = store.mark(update)
    if mark is None:
        if update > 0:
            log.warning("%s: no version published at update %d (an older store): the store is kept as it is",
                        store.path, update)
            return
        mark = Published(0, 0, 0, 0, {})  # killed before the first version: nothing of it is kept
    matches, players = store.cut_back(mark)
    for p in players:
        if p.path:
            store.file(p.path).unlink(missing_ok=True)
    if matches or players:
        log.warning("resume at update %d: the store is cut back to it; %d matches and the players %s of the "
                    "killed session after its checkpoint are dropped", update, len(matches),
                    [p.name for p in players])


def calibrate(store: LeagueStore, arena, matches: int, seed: int, opponent_nsrl: bool = True,
              cache: Path | None = None) -> None:
    """``matches`` matches of every pair of BT levels in the run's arena (regions in turn, sides swapped),
    recorded with purpose ``calibration``; nothing when the store holds them already (a resume). With
    ``opponent_nsrl`` false the levels play without the arena's NSRL rules, as they do in training.

    ``cache``: a directory of earlier runs' calibrations, one file per :func:`calibration_key` (the arena,
    the levels, the arena's and the trees' code, the setting): a run of the same arena takes them from
    there instead of playing them again, and leaves its own there."""
    if store.matches(purpose="calibration", last=1):
        return
    file = None if cache is None else cache / f"{calibration_key(arena, matches, seed, opponent_nsrl)}.json"
    records = _cached(file) if file is not None else None
    if records is None:
        records = _play_calibration(arena, matches, seed, opponent_nsrl)
        if file is not None:
            _write_cache(file, records)
    else:
        log.info("calibration: %d matches from %s", len(records), file)
    for a, b, score, side, region, length, match_seed in records:
        store.record_match(a, b, score, side_a=side, region=region, length=length, frames=0, seed=match_seed,
                           purpose="calibration")


def _play_calibration(arena, matches: int, seed: int, opponent_nsrl: bool) -> list[list]:
    """The calibration matches: [level a, level b, a's score, a's side, region, length, seed] each."""
    from league.bt import load_level
    from league.players import BTPlayer

    levels, records = list(BT_ANCHORS), []
    for i, a in enumerate(levels):
        for b in levels[i + 1:]:
            results = play_matches(lambda a=a: BTPlayer(load_level(a), arena.decision_hz),
                                   lambda b=b: BTPlayer(load_level(b), arena.decision_hz),
                                   seeds=range(seed, seed + matches), arena=arena, opponent_nsrl=opponent_nsrl)
            seed += matches
            records += [[a, b, r.score_a, r.side_a, r.region, r.length, r.seed] for r in results.outcomes]
            log.info("calibration: %s", results.summary())
    return records


def calibration_key(arena, matches: int, seed: int, opponent_nsrl: bool) -> str:
    """What the calibration's results depend on, as a digest: the arena config (and its map file), the
    levels' files, the code of the arena and of the trees, and the calibration's own setting."""
    import envs
    import league.bt
    from league.bt.levels import CONF_DIR

    digest = hashlib.sha256(json.dumps({"arena": dataclasses.asdict(arena), "matches": matches, "seed": seed,
                                        "opponent_nsrl": opponent_nsrl}, sort_keys=True, default=str).encode())
    files = [CONF_DIR / f"{name}.yaml" for name in BT_ANCHORS]
    files += [Path(arena.map_file)] if arena.map_file else []
    for package in (envs, league.bt):
        files += sorted(Path(package.__file__).parent.glob("*.py"))
    for f in files:
        digest.update(f.read_bytes())
    return digest.hexdigest()[:32]


def _cached(file: Path) -> list[list] | None:
    """A cache file's records; None when there is none or it cannot be read (then the matches are played)."""
    try:
        records = json.loads(file.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(records, list) or not records or not all(isinstance(r, list) and len(r) == 7 for r in records):
        log.warning("calibration cache %s is not a list of matches: played again", file)
        return None
    return records


def _write_cache(file: Path, records: list[list]) -> None:
    """Atomically, so a run reading it never sees half a file; a cache that cannot be written is no error."""
    if not records:
        return
    tmp = None
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=file.parent, prefix=file.name + ".", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(records, f)
        os.replace(tmp, file)
    except OSError as err:
        log.warning("calibration cache %s not written: %s", file, err)
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def retire_unreadable_snapshots(store: LeagueStore) -> None:
    """Retire, with a warning, every snapshot in the pool whose file is missing or not a whole torch file
    (a truncated write): the run goes on without it."""
    from models.snapshots import unreadable_reason

    for p in store.players(kind="snapshot"):
        if p.retired:
            continue
        reason = unreadable_reason(store.file(p.path)) if p.path else "no file"
        if reason is not None:
            log.warning("snapshot %s retired from the pool: %s", p.name, reason)
            store.retire(p.name, reason)


def _stored_stage(store: LeagueStore, stages, path: Path) -> int:
    """The curriculum's stage in the store: 0 on a fresh run; an older store's level name
    (``curriculum_level``) is the first stage playing that level."""
    stage = store.get_state(STAGE_KEY)
    if stage is None:
        level = store.get_state(OLD_LEVEL_KEY)
        if level is None:
            return 0
        names = [stage_player(s)[0] for s in stages]
        if level not in names:
            raise ValueError(f"{path}: the store's curriculum level {level!r} (state {OLD_LEVEL_KEY}, an older "
                             f"store's) is the opponent of no stage of league.curriculum: {names}")
        log.info("curriculum: the store's level %s is stage %d", level, names.index(level))
        return names.index(level)
    if isinstance(stage, bool) or not isinstance(stage, int) or not 0 <= stage < len(stages):
        raise ValueError(f"{path}: curriculum stage {stage!r} (state {STAGE_KEY}) is not one of the "
                         f"{len(stages)} stages of league.curriculum")
    return stage


def _facts(store: LeagueStore, stages) -> dict:
    """What the workers need besides players and matches: the index of the curriculum's stage."""
    return {STAGE_KEY: store.get_state(STAGE_KEY)} if stages else {}


class LeagueManager:
    """``train()``'s league hooks (see the module doc). ``evaluator`` plays the curriculum's
    evaluation rounds; by default :class:`PolicyEvaluation` of the config."""

    def __init__(self, config, run_dir: Path, store: LeagueStore, evaluator: Evaluator | None = None):
        self.config, self.store = config, store
        g = config.league
        self.snapshots = run_dir / "snapshots"
        self.snapshots.mkdir(exist_ok=True)
        for leftover in self.snapshots.glob("*.tmp"):  # a write killed half-way
            leftover.unlink(missing_ok=True)
        updates = config.collector.total_frames // config.frames_per_batch
        self.snapshot_every = max(1, min(g.snapshot_every, updates // max(g.min_snapshots, 1)))
        self.eval_every = max(1, min(g.eval_every, updates // max(g.min_evaluations, 1)))
        self.stages = list(g.curriculum)
        self.stage_names = [stage_player(s)[0] for s in self.stages]  # each stage's opponent in the store
        self.evaluator = evaluator if evaluator is not None else PolicyEvaluation(config, run_dir)
        self.run_dir = run_dir
        self._last_clip = 0  # the update of the last evaluation clip in tensorboard
        self.frames = self.updates = 0
        self._names: dict[int, str] = {}  # player id -> name (ids never change)
        self.recent: collections.deque = collections.deque(maxlen=MIX_WINDOW)  # (kind, opponent) of each match
        self.by_region = [collections.deque(maxlen=REGION_WINDOW) for _ in range(NUM_REGIONS)]  # learner won?
        self._shown: set[str] = set()  # snapshots with a mix scalar last time
        self._pending: dict[str, float] = {}  # scalars of this update's on_update, returned by on_matches
        self._unfitted: str | None = None  # a snapshot taken by this update's on_update, its fit logged by on_matches
        kinds = {p.name: p.kind for p in store.players()}
        for m in store.matches(purpose="train", last=MIX_WINDOW):  # a resumed run's windows go on where they were
            self._remember("mirror" if not m.rated else kinds[m.player_b], m.player_b, m.region, m.score_a == 1.0)

    @property
    def stage(self) -> int | None:
        """The index of the curriculum's current stage (None without a curriculum)."""
        return self.store.get_state(STAGE_KEY) if self.stages else None

    @property
    def level(self) -> str | None:
        """The current stage's opponent, as named in the store (None without a curriculum)."""
        return self.stage_names[self.stage] if self.stages else None

    # -- hooks ---------------------------------------------------------------------

    def on_update(self, networks: nn.Module, counters) -> None:
        self.frames, self.updates = counters.frames, counters.updates
        if counters.updates % self.snapshot_every == 0:
            self._snapshot(networks, counters)
        if self.stages and counters.updates % self.eval_every == 0:
            self._evaluate(networks, counters)

    def on_matches(self, matches: list[TrainingMatch]) -> dict[str, float]:
        for m in matches:
            opponent = self._name(m.opponent_id)  # the learner's own id in a mirror match
            self.store.record_match(LEARNER_NAME, opponent, m.score, side_a=m.learner_slot,
                                    region=m.region, length=m.steps, frames=self.frames, seed=m.seed,
                                    purpose="train", version=m.policy_version)
            self._remember(OPPONENT_KINDS[m.opponent_kind], opponent, m.region, m.outcome == WIN)
        if self._unfitted is not None:  # with this batch in: the matches of the versions nearest it
            fit = fitted_ratings(self.store.players(), self.store.matches()).get(self._unfitted, np.nan)
            if np.isfinite(fit):
                self._pending["league/elo_fit_snapshot"] = fit
            self._unfitted = None
        # the train() loop asks the (synchronous) workers for the next batch only after this returns
        self.store.publish(self.updates, **_facts(self.store, self.stages))
        scalars, self._pending = {**self._pending, **self.scalars()}, {}
        return scalars

    # -- parts -----------------------------------------------------------------------

    def _name(self, player_id: int) -> str:
        if player_id not in self._names:
            self._names[player_id] = self.store.player_name(player_id)
        return self._names[player_id]

    def _remember(self, kind: str, opponent: str, region: int, won: bool) -> None:
        self.recent.append((kind, opponent))
        if kind != "mirror":  # the learner against itself tells nothing about a region
            self.by_region[region].append(won)

    def _snapshot(self, networks: nn.Module, counters) -> None:
        from models.snapshots import save_policy_weights

        name = f"snap-{counters.updates}"
        if self.store.player(name) is not None:  # taken before a kill, replayed on resume: never altered
            return
        relative = f"{self.snapshots.name}/{name}.pt"  # to the run directory: a moved run still finds it
        save_policy_weights(networks, self.snapshots / f"{name}.pt")
        self.store.add_player(name, "snapshot", frames=counters.frames, parent=LEARNER_NAME, path=relative,
                              rating=self.store.player(LEARNER_NAME).rating, meta={"version": counters.updates})
        log.info("snapshot %s at %d frames", name, counters.frames)
        matches = self.config.league.snapshot_eval_matches
        for i, level in enumerate(BT_ANCHORS if matches else ()):
            self._rate_snapshot(name, networks, counters, level, matches,
                                self.config.seed + SNAPSHOT_EVAL_SEED * counters.updates + i)
        self._unfitted = name
        self._clip(counters)

    def _rate_snapshot(self, name: str, networks: nn.Module, counters, level: str, matches: int, seed: int) -> None:
        """The snapshot's evaluation round against one BT level, in the arena's conditions: its own matches."""
        from league.train.config import CurriculumStage

        results = self.evaluator(networks, CurriculumStage(opponent=level), matches, seed)
        for r in results:
            self.store.record_match(name, level, r.score_a, side_a=r.side_a, region=r.region,
                                    length=r.length, frames=counters.frames, seed=r.seed, purpose="eval")

    def _evaluate(self, networks: nn.Module, counters) -> None:
        g, stage = self.config.league, self.stage
        name = self.stage_names[stage]
        results = self.evaluator(networks, self.stages[stage], g.eval_matches,
                                 self.config.seed + EVAL_SEED * counters.updates)
        for r in results:
            self.store.record_match(LEARNER_NAME, name, r.score_a, side_a=r.side_a, region=r.region,
                                    length=r.length, frames=counters.frames, seed=r.seed, purpose="eval",
                                    version=counters.updates)
        rate = sum(r.outcome == WIN for r in results) / max(len(results), 1)
        floor = curriculum_floor([s.floor for s in self.stages], stage)
        new = next_curriculum_stage(stage, len(self.stages), rate, len(results), g.curriculum_threshold,
                                    g.eval_matches, g.curriculum_demote_below, floor)
        log.info("evaluation at update %d: %.0f%% won of %d at curriculum stage %d (%s)", counters.updates,
                 100 * rate, len(results), stage, name)
        if new != stage:
            log.info("curriculum: %s from stage %d (%s) to stage %d (%s) at update %d",
                     "promoted" if new > stage else "demoted", stage, name, new, self.stage_names[new],
                     counters.updates)
            self.store.set_state(STAGE_KEY, new)
        self._pending["curriculum/eval_win_rate"] = rate
        self._clip(counters)

    def _clip(self, counters) -> None:
        """Every ``logger.video_every`` updates, one match of the newest evaluation round as a clip in tensorboard."""
        every = self.config.logger.video_every
        folder = getattr(self.evaluator, "last_round", None)
        if every <= 0 or folder is None or not self.config.logger.tensorboard:
            return
        if counters.updates - self._last_clip < every:
            return
        first = next(iter(sorted(folder.glob("*.npz"))), None)
        if first is None:
            return
        from league.watch import clip_to_tensorboard

        self._last_clip = counters.updates
        try:
            clip_to_tensorboard(first, self.run_dir / "tensorboard", "eval/match", counters.frames)
        except Exception:  # a picture for tensorboard is not worth a run: say so, and train on
            log.exception("could not draw the evaluation clip of %s; training goes on without it", first)

    def scalars(self) -> dict[str, float]:
        """Tensorboard: ``league/elo_online_learner`` (the learner's online rating; the report's is the batch
        fit, logged for each new snapshot as ``league/elo_fit_snapshot``), ``mix/kind_<kind>`` and
        ``mix/<opponent>`` (share of the recent training matches; a snapshot's share from its first match on,
        0 once it is out of the window), ``region/win_rate_<r>`` (recent non-mirror matches) and
        ``curriculum/stage`` (index)."""
        out = {"league/elo_online_learner": self.store.player(LEARNER_NAME).rating}
        if self.recent:
            n = len(self.recent)
            kinds = collections.Counter(kind for kind, _ in self.recent)
            names = collections.Counter(name for _, name in self.recent)
            shown = LEAGUE_KINDS + (("random",) if RANDOM_OPPONENT in self.stage_names else ())
            out |= {f"mix/kind_{kind}": kinds[kind] / n for kind in shown}
            out |= {f"mix/{bt}": names[bt] / n for bt in dict.fromkeys([*BT_ANCHORS, *self.stage_names])}
            played = {name for kind, name in self.recent if kind == "snapshot"}
            out |= {f"mix/{name}": names[name] / n for name in sorted(played | self._shown)}
            self._shown = played
        out |= {f"region/win_rate_{r}": float(np.mean(w)) for r, w in enumerate(self.by_region) if w}
        if self.stages:
            out["curriculum/stage"] = float(self.stage)
        return out


class PolicyEvaluation:
    """The default evaluator: the learner's current weights (copied) in a curriculum stage's matches,
    ``collector.lanes`` matches side by side on the run's arena. With a run directory it keeps the
    replays of the last ``league.eval_replays`` rounds under ``RUN_DIR/replays/`` (``last_round``: the
    newest round's folder)."""

    def __init__(self, config, run_dir: Path | None = None):
        self.config = config
        self.policy = None  # built at the first round
        keep = config.league.eval_replays
        self.replays = None if run_dir is None or keep <= 0 else Path(run_dir) / "replays"
        self.last_round: Path | None = None

    def __call__(self, networks: nn.Module, stage, matches: int, seed: int) -> list[MatchOutcome]:
        from models.policy import build_policy

        if self.policy is None:
            self.policy = build_policy(self.config.model)
        self.policy.networks.load_state_dict(networks.state_dict())
        folder = None
        if self.replays is not None:  # a round is named by its seed, unique per update and opponent
            folder = self.replays / f"round-{seed}-{stage.opponent.replace(':', '_').replace('/', '_')}"
            shutil.rmtree(folder, ignore_errors=True)  # a round replayed after a resume
        results = evaluation_matches(self.policy, self.config.env, stage, matches, self.config.collector.lanes,
                                     seed, opponent_nsrl=self.config.league.opponent_nsrl, replays=folder)
        if folder is not None:
            self.last_round = folder
            rounds = sorted((p for p in self.replays.glob("round-*") if p.is_dir()), key=lambda p: p.stat().st_mtime)
            for old in rounds[:-self.config.league.eval_replays]:
                shutil.rmtree(old, ignore_errors=True)
        return results


def evaluation_matches(policy, arena, stage, matches: int, lanes: int, seed: int,
                       opponent_nsrl: bool = True, replays: Path | None = None) -> list[MatchOutcome]:
    """``matches`` matches of ``policy`` (player A, the spawn slots in turn, regions drawn uniformly from
    ``seed``) in a curriculum stage's conditions against its opponent (a ``CurriculumStage``, or a BT level's
    name: that level in the arena's conditions), ``lanes`` side by side, actions sampled as in training;
    ``replays``: a folder to save each match's replay in."""
    from league.players import BTPlayer, FrozenPolicy, PolicyPlayer, RandomPlayer
    from league.train.config import CurriculumStage

    if isinstance(stage, str):
        stage = CurriculumStage(opponent=stage)
    level, options = stage_level(stage), stage_options(stage)
    rng = np.random.default_rng(seed)
    specs = [MatchSpec(seed=int(rng.integers(2 ** 31 - 1)), region=int(rng.integers(NUM_REGIONS)), side_a=i % 2,
                       options=dict(options)) for i in range(matches)]
    frozen = FrozenPolicy(policy.config, None, weights=policy.networks.state_dict(), name=LEARNER_NAME)
    opponent = RandomPlayer if level is None else (lambda: BTPlayer(level, arena.decision_hz))
    results = play_matches(lambda: PolicyPlayer(frozen), opponent, specs=specs, arena=arena, lanes=lanes,
                           opponent_nsrl=opponent_nsrl, replays=replays)
    return list(results.outcomes)
