"""NSRL against pure RL: the paper's three results (SPEC section 4) as one run.

    python -m league.run +experiment=nsrl_vs_rl [scale=smoke] [KEY=VALUE ...]
    python -m league.run resume=RUN_DIR      # continues the arm in progress, then measures

Two arms train one after the other with the same budget, seed, network and
opponent (the one BT level of ``league.opponents``), each a normal resumable
training run in its own directory: ``RUN_DIR/nsrl`` with both NSRL rules on
(navmesh and shooting rule) and ``RUN_DIR/rl`` with both off. Each keeps
``paper.curve_points`` snapshots spread evenly over its training, and one of the
untrained network, in ``RUN_DIR/ARM/snapshots/``. Then both are measured in
evaluation matches, never from training episodes, in the game they were trained
in (their own rules):

1. ``winrate.png``: the win rate of every snapshot against the BT level over
   ``paper.eval_matches`` matches (the same seeds for every snapshot and both
   arms, every spawn region from both sides), with 95% Wilson intervals;
2. ``coverage.png``: the final policies' positions over ``paper.coverage_matches``
   matches spawning anywhere on the map with a timeout of
   ``paper.coverage_max_steps``, as heat maps with the share of the map's walkable
   10 m cells visited;
3. ``bullets.png``: every round the final policies fire in the shooting range, a
   ``bt_static`` target at each of ``paper.range_distances``, as (right, up) misses
   in the target plane with their spread statistics.

The numbers go to ``RUN_DIR/results.json`` and ``results.md``, the figures also to
``RUN_DIR/tensorboard`` as images. Every measurement is saved as it is made
(``RUN_DIR/ARM/measurements/``), so a resumed run only makes the missing ones.
"""

from __future__ import annotations

import copy
import json
import logging
import math
import multiprocessing
import signal
import threading
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from envs import ArenaConfig
from envs.parallel_env import build_map
from envs.sim import PART_TORSO, PARTS, ST_STAND
from league.experiments.scenarios import (
    coverage_arena, coverage_episodes, range_arena, range_distance, range_episodes, record, with_rules,
)
from league.figures import (
    COVERAGE_CELL, coverage_counts, impact_offsets, plot_bullets, plot_coverage, plot_winrate, walkable_cells,
    wilson_interval,
)
from league.matchmaking import NUM_REGIONS
from league.match import MatchSpec
from league.players import BTPlayer, FrozenPolicy, PolicyPlayer
from league.run import train_run
from league.train.checkpoints import list_checkpoints, load_latest
from league.train.config import ConfigError, TrainConfig
from models.policy import build_policy
from models.snapshots import save_policy_weights

log = logging.getLogger(__name__)
# arm -> (NSRL rules on, label in the figures)
ARMS = {"nsrl": (True, "NSRL (rules on)"), "rl": (False, "pure RL (rules off)")}
TARGET = "bt_static"  # the shooting range's target
# Evaluation seeds, apart from any training seed: the same matches for every snapshot and both arms.
EVAL_SEED, COVERAGE_SEED, RANGE_SEED = 1_000_000, 2_000_000, 3_000_000


def run(config: TrainConfig, run_dir: Path, stop: threading.Event | None = None) -> dict | None:
    """Train both arms (or continue the one in progress), measure them, write the figures and
    results. Returns the results, or None when stopped before the end (continue with resume)."""
    stop = stop if stop is not None else threading.Event()
    try:
        opponent = _opponent_level(config)
        range_episodes(config.env, config.paper.range_distances, 1, 0)  # the distances fit the map
    except ValueError as err:
        raise ConfigError(str(err)) from None
    for arm in ARMS:
        arm_dir, arm_config = run_dir / arm, arm_config_of(config, arm)
        arm_dir.mkdir(exist_ok=True)
        (arm_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(arm_config)))
        latest = load_latest(arm_dir / "checkpoints") if list_checkpoints(arm_dir / "checkpoints") else None
        if latest is None or not _budget_spent(config, latest[0]["counters"]):
            log.info("arm %s: training in %s (NSRL rules %s)", arm, arm_dir, "on" if ARMS[arm][0] else "off")
            _save_initial_snapshot(arm_config, arm_dir)
            train_run(arm_config, arm_dir, resume=latest is not None, stop=stop,
                      on_update=_snapshotter(arm_config, arm_dir))
            if stop.is_set():
                log.warning("stopped in arm %s; continue with: python -m league.run resume=%s", arm, run_dir)
                return None
        _save_final_snapshot(arm_config, arm_dir)
    results = measure_arms(config, run_dir, opponent, stop)
    if results is None:
        log.warning("stopped while measuring; continue with: python -m league.run resume=%s", run_dir)
        return None
    return write_results(config, run_dir, opponent, results)


def _opponent_level(config: TrainConfig) -> str:
    """The BT level both arms are evaluated against: the one opponent of a fixed league, or the last
    stage of a curriculum of BT levels only (both arms climb the same ladder towards it)."""
    lg = config.league
    if lg.source == "fixed" and len(lg.opponents) == 1 and lg.opponents[0].kind == "bt":
        return lg.opponents[0].name
    if lg.source == "league" and lg.curriculum and lg.latest_self == 0 and lg.snapshots == 0:
        return lg.curriculum[-1].opponent
    raise ConfigError(f"league={lg.source}/{[(o.kind, o.name) for o in lg.opponents]}: nsrl_vs_rl expects "
                      f"league.source=fixed with one opponent of kind bt (e.g. league=bt_easy), or a "
                      f"curriculum of BT levels with latest_self=0 and snapshots=0 (league=curriculum_bt_easy)")


def _budget_spent(config: TrainConfig, counters: dict) -> bool:
    """Whether an arm has trained its budget: collector.total_frames, or time_limit_minutes of its own."""
    limit_s = 60.0 * config.time_limit_minutes or float("inf")
    return counters["frames"] >= config.collector.total_frames or counters["seconds"] >= limit_s


def arm_config_of(config: TrainConfig, arm: str) -> TrainConfig:
    """One arm's training config: the experiment's, with both NSRL rules on (nsrl) or off (rl)."""
    arm_config = copy.deepcopy(config)
    arm_config.env = with_rules(config.env, ARMS[arm][0])
    arm_config.experiment = f"{config.experiment}.{arm}"  # not the driver's name: resuming it alone just trains
    arm_config.resume = None
    return arm_config


def _snapshot_path(arm_dir: Path, frames: int) -> Path:
    return arm_dir / "snapshots" / f"frames-{frames:012d}.pt"


def snapshots(arm_dir: Path) -> list[tuple[int, Path]]:
    """(frames, weights file) of an arm's curve snapshots, oldest first."""
    found = sorted((arm_dir / "snapshots").glob("frames-*.pt"))
    return [(int(p.stem.split("-")[1]), p) for p in found]


def _save_initial_snapshot(config: TrainConfig, arm_dir: Path) -> None:
    """The curve's first point: an untrained network of the run's seed."""
    path = _snapshot_path(arm_dir, 0)
    if path.is_file():
        return
    path.parent.mkdir(exist_ok=True)
    torch.manual_seed(config.seed)
    save_policy_weights(build_policy(config.model).networks, path)


def _snapshotter(config: TrainConfig, arm_dir: Path):
    """train()'s on_update: the weights every 1/curve_points of the run (of its frames, or of its
    minutes under time_limit_minutes) and after its last update (_save_final_snapshot for a time
    budget: the update that spends it is only known after it). A snapshot taken after the last
    checkpoint of a killed run is replaced on resume by the one of the run that goes on (the curve
    follows the weights that were finally trained)."""
    total = config.collector.total_frames
    updates = -(-total // config.frames_per_batch)
    points = min(config.paper.curve_points, updates)
    at = {round(k * updates / points) for k in range(1, points + 1)}
    limit_s = 60.0 * config.time_limit_minutes
    taken: set[int] | None = None  # the time points saved (the first update of a session: those before it)

    def on_update(networks, counters) -> None:
        nonlocal taken
        if limit_s:
            point = int(points * counters.seconds / limit_s)  # time points passed (seconds: before this update)
            if taken is None:  # resumed: drop what the killed session saved after its checkpoint
                taken = set(range(1, point + 1))
                for frames, path in snapshots(arm_dir):
                    if frames > counters.frames - config.frames_per_batch:
                        path.unlink()
            if 0 < point < points and point not in taken:
                taken.add(point)
                save_policy_weights(networks, _snapshot_path(arm_dir, counters.frames))
        elif counters.updates in at or counters.frames >= total:
            save_policy_weights(networks, _snapshot_path(arm_dir, counters.frames))

    return on_update


def _save_final_snapshot(config: TrainConfig, arm_dir: Path) -> None:
    """The curve's last point: the arm's final weights (its newest checkpoint), if not saved yet."""
    state, _ = load_latest(arm_dir / "checkpoints")
    path = _snapshot_path(arm_dir, state["counters"]["frames"])
    if not path.is_file():
        networks = build_policy(config.model).networks
        networks.load_state_dict(state["networks"])
        save_policy_weights(networks, path)


# -- measurements ---------------------------------------------------------------------------------

def _policy(config: TrainConfig, weights: Path):
    frozen = FrozenPolicy(config.model, weights)
    return lambda: PolicyPlayer(frozen)


def _bt(level: str, arena: ArenaConfig):
    return lambda: BTPlayer(level, arena.decision_hz)


def eval_episodes(matches: int) -> list[MatchSpec]:
    """Evaluation matches: the regions in turn, each from both spawn slots in turn."""
    return [MatchSpec(seed=EVAL_SEED + i, region=i % NUM_REGIONS, side_a=(i // NUM_REGIONS) % 2)
            for i in range(matches)]


def _json(value) -> str:
    """Standard JSON: NaN (a statistic of no rounds, a round not fired at the target) as null."""
    def plain(v):
        if isinstance(v, float) and math.isnan(v):
            return None
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v
    return json.dumps(plain(value), indent=1)


def _cached(path: Path, make):
    """The JSON in ``path``, or ``make()`` saved there (atomically) first."""
    if path.is_file():
        return json.loads(path.read_text())
    value = make()
    tmp = path.with_suffix(".tmp")
    tmp.write_text(_json(value))
    tmp.replace(path)
    return json.loads(path.read_text())


def measure_arms(config: TrainConfig, run_dir: Path, opponent: str, stop: threading.Event) -> dict | None:
    """Both arms' measurements: side by side in two processes when the run trains with two or more
    collector workers (the cores are there), else one after the other. None when stopped."""
    arms = {arm: arm_config_of(config, arm) for arm in ARMS}
    if config.collector.workers < 2:
        results = {}
        for arm, arm_config in arms.items():
            results[arm] = measure(arm_config, run_dir / arm, opponent, stop)
            if results[arm] is None:
                return None
        return results
    pool = multiprocessing.get_context("spawn").Pool(len(arms), initializer=_measuring_process)
    try:
        jobs = {arm: pool.apply_async(measure, (arm_config, run_dir / arm, opponent))
                for arm, arm_config in arms.items()}
        while not all(job.ready() for job in jobs.values()):
            if stop.wait(1.0):
                return None  # what was measured is saved; the rest is measured on resume
        return {arm: job.get() for arm, job in jobs.items()}
    finally:
        pool.terminate()
        pool.join()


def _measuring_process() -> None:
    """A measuring process: one torch thread; signals are the parent's to handle (it ends the process)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s][%(levelname)s] - %(message)s")


def measure(config: TrainConfig, arm_dir: Path, opponent: str, stop: threading.Event | None = None) -> dict | None:
    """Every measurement of one arm (its curve, coverage and shooting range), each saved as made;
    None when ``stop`` is set before the end."""
    stop = stop if stop is not None else threading.Event()
    out_dir = arm_dir / "measurements"
    out_dir.mkdir(exist_ok=True)
    p, arena = config.paper, config.env
    curve = []
    for frames, weights in snapshots(arm_dir):
        if stop.is_set():
            return None

        def winrate(weights=weights):
            rec = record(_policy(config, weights), _bt(opponent, arena), arena, eval_episodes(p.eval_matches),
                         p.eval_lanes, replays=out_dir / f"replays-{frames:012d}" if p.replays else None,
                         opponent_nsrl=config.league.opponent_nsrl)
            r = rec.results
            return {"wins": r.wins, "draws": r.draws, "losses": r.losses, "matches": r.matches,
                    "mean_length": r.mean_length}

        point = _cached(out_dir / f"winrate-{frames:012d}.json", winrate)
        curve.append({"frames": frames, **point})
        log.info("%s at %d frames: %d W / %d D / %d L of %d vs %s", arm_dir.name, frames, point["wins"],
                 point["draws"], point["losses"], point["matches"], opponent)
    final = snapshots(arm_dir)[-1][1]
    if stop.is_set():
        return None
    coverage = _cached(out_dir / "coverage.json", lambda: _coverage(config, final, opponent))
    if stop.is_set():
        return None
    bullets = _cached(out_dir / "range.json", lambda: _range(config, final))
    return {"curve": curve, "coverage": coverage, "range": bullets, "final_snapshot": final.name}


def _coverage(config: TrainConfig, weights: Path, opponent: str) -> dict:
    arena = coverage_arena(config.env, config.paper.coverage_max_steps)
    rec = record(_policy(config, weights), _bt(opponent, arena), arena,
                 coverage_episodes(config.paper.coverage_matches, COVERAGE_SEED), config.paper.eval_lanes,
                 opponent_nsrl=config.league.opponent_nsrl)
    w, h = arena.map_size
    counts = coverage_counts(np.concatenate(rec.positions), w, h)
    r = rec.results
    return {"counts": counts.tolist(), "matches": r.matches, "steps": int(counts.sum()),
            "wins": r.wins, "draws": r.draws, "losses": r.losses, "mean_length": r.mean_length}


def _range(config: TrainConfig, weights: Path) -> dict:
    """Every round fired in the range: the distance, the (right, up) miss in metres and whether it hit."""
    p = config.paper
    arena = range_arena(config.env, p.range_steps)
    episodes = range_episodes(arena, p.range_distances, p.range_episodes, RANGE_SEED)
    rec = record(_policy(config, weights), _bt(TARGET, arena), arena, episodes, p.eval_lanes,
                 opponent_nsrl=config.league.opponent_nsrl)
    rounds = []
    for episode, shots in zip(episodes, rec.shots):
        if not len(shots):
            continue
        offsets = impact_offsets(shots[:, 0:3], shots[:, 3:6], shots[:, 7:10])
        span = np.linalg.norm(shots[:, 7:10] - shots[:, 0:3], axis=1)
        for (right, up), part, d in zip(offsets, shots[:, 6], span):
            rounds.append([range_distance(episode), float(right), float(up), bool(part >= 0), float(d)])
    return {"rounds": rounds, "episodes": len(episodes), "steps": p.range_steps}


# -- figures and results --------------------------------------------------------------------------

def target_silhouette() -> list[tuple[float, float, float, float]]:
    """The standing target's head, torso and legs as (x, y, width, height) around its torso centre,
    as seen from the front."""
    stand = PARTS[ST_STAND]
    centre = 0.5 * (stand[PART_TORSO, 0] + stand[PART_TORSO, 1])
    return [(-r, z0 - centre, 2 * r, z1 - z0) for z0, z1, r, _ in stand]


def write_results(config: TrainConfig, run_dir: Path, opponent: str, results: dict) -> dict:
    """winrate.png, coverage.png, bullets.png, results.json and results.md in the run directory, and
    the figures and win rates in its tensorboard."""
    labels = {arm: ARMS[arm][1] for arm in results}
    curves = {labels[a]: [(c["frames"], c["wins"], c["matches"]) for c in r["curve"]] for a, r in results.items()}
    trained = {arm: load_latest(run_dir / arm / "checkpoints")[0]["counters"] for arm in results}
    budget = (f"{config.time_limit_minutes:g} minutes of training per arm" if config.time_limit_minutes
              else f"{config.collector.total_frames:,} frames per arm")
    plot_winrate(curves, run_dir / "winrate.png", opponent,
                 title=f"Win rate vs {opponent} over training: evaluation matches "
                       f"({config.paper.eval_matches} per point, 95% Wilson intervals)")

    arena = coverage_arena(config.env, config.paper.coverage_max_steps)
    arena_map = build_map(arena)
    walkable = walkable_cells(arena_map.blocked, arena_map.cell_size)
    counts = {labels[a]: np.array(r["coverage"]["counts"]) for a, r in results.items()}
    w, h = arena.map_size
    fractions = plot_coverage(counts, w, h, run_dir / "coverage.png", walkable,
                              title=f"Positions over {config.paper.coverage_matches} matches vs {opponent}, "
                                    f"spawns anywhere, up to {config.paper.coverage_max_steps} steps each")

    angle = math.radians(config.env.nsrl.confidence_angle_deg)
    panels, hits = {}, {}
    for arm, r in results.items():
        rounds = np.array(r["range"]["rounds"], np.float64).reshape(-1, 5)  # null offsets: NaN
        panels[labels[arm]] = {d: rounds[rounds[:, 0] == d, 1:3] for d in config.paper.range_distances}
        hits[labels[arm]] = {d: rounds[rounds[:, 0] == d, 3] > 0 for d in config.paper.range_distances}
    spread = plot_bullets(panels, run_dir / "bullets.png", hits, lambda d: d * math.tan(angle), target_silhouette(),
                          title=f"Shooting range: every round at a standing {TARGET} target, "
                                f"{config.paper.range_episodes} x {config.paper.range_steps} steps per distance "
                                f"(dashed: the shooting rule's region)")

    summary = {"experiment": config.experiment, "opponent": opponent, "budget": budget, "seed": config.seed,
               "paper": OmegaConf.to_container(OmegaConf.structured(config.paper)), "arms": {}}
    for arm, r in results.items():
        label = labels[arm]
        curve = [{**c, "win_rate": c["wins"] / c["matches"],
                  "win_rate_interval": list(wilson_interval(c["wins"], c["matches"]))} for c in r["curve"]]
        cov = {k: v for k, v in r["coverage"].items() if k != "counts"}
        cov.update(visited_fraction=fractions[label], cells_visited=int((counts[label] > 0).sum()),
                   walkable_cells=int(walkable.sum()), cell_m=COVERAGE_CELL)
        summary["arms"][arm] = {"label": label, "rules": ARMS[arm][0], "final_snapshot": r["final_snapshot"],
                                "frames": int(trained[arm]["frames"]),
                                "minutes": round(trained[arm]["seconds"] / 60, 1), "winrate": curve, "coverage": cov,
                                "range": {f"{d:g}": spread[label][d] for d in config.paper.range_distances}}
    (run_dir / "results.json").write_text(_json(summary))
    (run_dir / "results.md").write_text(results_markdown(summary))
    _to_tensorboard(run_dir, summary)
    log.info("wrote %s: winrate.png, coverage.png, bullets.png, results.json, results.md", run_dir)
    print(results_markdown(summary))
    return summary


def results_markdown(summary: dict) -> str:
    """The numbers of results.json as markdown tables."""
    arms = summary["arms"]
    lines = [f"# NSRL vs pure RL against {summary['opponent']}", "",
             f"{summary['budget'][0].upper()}{summary['budget'][1:]}, seed {summary['seed']}; win rates from "
             f"evaluation matches with 95% Wilson intervals.", "",
             "| | " + " | ".join(a["label"] for a in arms.values()) + " |",
             "| --- |" + " --- |" * len(arms)]

    def row(name, cells):
        lines.append(f"| {name} | " + " | ".join(cells) + " |")

    def rate(c):
        lo, hi = c["win_rate_interval"]
        return f"{100 * c['win_rate']:.0f}% ({100 * lo:.0f}-{100 * hi:.0f}%, {c['matches']} matches)"

    row("trained", [f"{a['frames']:,} frames in {a['minutes']:g} min" for a in arms.values()])
    row("win rate, untrained", [rate(a["winrate"][0]) for a in arms.values()])
    row("win rate, trained", [rate(a["winrate"][-1]) for a in arms.values()])
    row("draws / losses, trained", [f"{a['winrate'][-1]['draws']} / {a['winrate'][-1]['losses']}"
                                    for a in arms.values()])
    row("map cells visited", [f"{100 * a['coverage']['visited_fraction']:.1f}% ({a['coverage']['cells_visited']} of "
                              f"{a['coverage']['walkable_cells']})" for a in arms.values()])
    for d in next(iter(arms.values()))["range"]:
        def shot(s):
            if not s["shots"]:
                return "no rounds fired"
            text = f"{s['shots']} rounds, {100 * s['hit_rate']:.0f}% hit"
            if s["shots"] > s["wide"]:
                text += (f", mean r {s['mean_radius']:.2f} m, CEP50 {s['cep50']:.2f} m, "
                         f"{100 * s['inside_confidence']:.0f}% in the rule's region")
            return text + (f", {s['wide']} not at the target" if s["wide"] else "")
        row(f"range at {d} m", [shot(a["range"][d]) for a in arms.values()])
    return "\n".join(lines) + "\n"


def _to_tensorboard(run_dir: Path, summary: dict) -> None:
    from torch.utils.tensorboard import SummaryWriter

    from league.figures import figures_to_tensorboard

    step = max(a["frames"] for a in summary["arms"].values())
    figures_to_tensorboard(run_dir / "tensorboard", {f"nsrl_vs_rl/{name}": run_dir / f"{name}.png"
                                                     for name in ("winrate", "coverage", "bullets")}, step)
    with SummaryWriter(str(run_dir / "tensorboard")) as writer:
        for arm, a in summary["arms"].items():
            for c in a["winrate"]:
                writer.add_scalar(f"nsrl_vs_rl/win_rate_{arm}", c["win_rate"], c["frames"])
            writer.add_scalar(f"nsrl_vs_rl/coverage_{arm}", a["coverage"]["visited_fraction"], step)
