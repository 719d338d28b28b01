"""The scenarios of the paper's measurements (league/experiments/scenarios.py): the recorder keeps
exactly where a player went, and in the shooting range the rounds land where the rules say."""

import math

import numpy as np
import pytest

from envs import make_config, parallel_env
from envs import spaces as sp
from league.match import MatchSpec
from league.experiments.scenarios import (
    coverage_arena, coverage_episodes, range_arena, range_distance, range_episodes, record, with_rules,
)
from league.figures import coverage_counts, coverage_fraction, impact_offsets, walkable_cells
from league.players import BTPlayer

RULE_ANGLE = math.atan(40.0 / 1500.0)  # the confidence region's angular radius (NsrlConfig's default)


class Walker:
    """Runs east (along its view) for 120 steps, then north (90 degrees left) for 40, then stands."""

    name = "walker"

    def reset(self, seed):
        self.t = 0

    def act(self, observation):
        a = sp.NOOP_ACTION.copy()
        a[sp.H_MOVE_TYPE] = sp.MOVE_RUN
        a[sp.H_MOTION] = (sp.MOTION_ANGLES_DEG.index(0.0) if self.t < 120
                          else sp.MOTION_ANGLES_DEG.index(90.0) if self.t < 160 else sp.MOTION_NONE)
        self.t += 1
        return a


class Trigger:
    """Holds the barrel where it is and fires whenever it may."""

    name = "trigger"

    def reset(self, seed):
        pass

    def act(self, observation):
        a = sp.NOOP_ACTION.copy()
        a[sp.H_FIRE] = observation["head_masks"][sp.HEAD_OFFSETS[sp.H_FIRE] + 1]
        return a


def static_target():
    return BTPlayer("bt_static")


def test_a_player_walking_a_known_route_visits_exactly_its_cells():
    arena = make_config(terrain="flat", map_size=(100.0, 80.0), max_steps=170)
    # 0.35 m a step at run speed: from x = 3 to 45 along y = 55, then north to y = 69
    spawn = [(3.0, 55.0, 0.0), (90.0, 10.0, 0.0)]
    rec = record(Walker, static_target, arena, [MatchSpec(seed=0, options={"spawn": spawn})])
    assert rec.positions[0][-1] == pytest.approx((45.0, 69.0), abs=1e-4)
    counts = coverage_counts(rec.positions[0], 100.0, 80.0, cell=10.0)
    expected = np.zeros((8, 10), bool)
    expected[5, 0:5] = True  # y 50-60, x 0-50
    expected[6, 4] = True  # y 60-70 at x 40-50
    assert np.array_equal(counts > 0, expected)
    assert counts.sum() == 171  # the spawn and every one of the 170 steps
    env = parallel_env(config=arena)
    walkable = walkable_cells(env.arena_map.blocked, env.arena_map.cell_size, 10.0)
    assert walkable.all()  # an open field: every cell has ground to stand on
    assert coverage_fraction(counts, walkable) == pytest.approx(6 / 80)


def test_walkable_cells_leave_out_cells_an_agent_cannot_stand_in():
    blocked = np.zeros((40, 40), bool)  # 20 x 20 m in 0.5 m cells
    blocked[0:20, 0:20] = True  # a building filling the cell (0, 0)
    blocked[20:40, 20:30] = True  # half of the cell (1, 1): still walkable
    assert walkable_cells(blocked, 0.5, 10.0).tolist() == [[False, True], [True, True]]


def test_coverage_matches_spawn_anywhere_and_last_long():
    arena = coverage_arena(make_config(), 5000)
    assert arena.spawn_area == "map" and arena.max_steps == 5000
    episodes = coverage_episodes(4, seed=7)
    assert [e.seed for e in episodes] == [7, 8, 9, 10] and [e.side_a for e in episodes] == [0, 1, 0, 1]


def _range(rules: bool, distances=(10.0, 25.0, 50.0), **rifle):
    arena = range_arena(with_rules(make_config(rifle=rifle), rules), 40)
    episodes = range_episodes(arena, distances, 2, seed=0)
    rec = record(Trigger, static_target, arena, episodes)
    return episodes, rec


def test_with_the_shooting_rule_on_every_impact_in_the_range_lies_in_the_confidence_region():
    episodes, rec = _range(rules=True)
    for episode, shots in zip(episodes, rec.shots):
        assert len(shots) >= 25
        offsets = impact_offsets(shots[:, 0:3], shots[:, 3:6], shots[:, 7:10])
        span = np.linalg.norm(shots[:, 7:10] - shots[:, 0:3], axis=1)
        assert span == pytest.approx(np.hypot(range_distance(episode), 1.62 - 1.175), abs=1e-3)  # eye to torso centre
        radius = np.hypot(offsets[:, 0], offsets[:, 1])
        assert (radius <= span * math.tan(RULE_ANGLE) * (1 + 1e-3)).all()
        assert radius.max() > 0.5 * span.max() * math.tan(RULE_ANGLE)  # the region is used, not only its centre
        if range_distance(episode) == 10.0:  # the region (27 cm) is about the torso's size: most rounds hit
            assert (shots[:, 6] >= 0).mean() >= 0.75


def _pitch(shots: np.ndarray) -> np.ndarray:
    d = shots[:, 3:6] - shots[:, 0:3]
    return np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))


def _recoil_climb(rounds: int, kick_deg: float, recovery_per_s: float = 6.0, period_s: float = 0.1) -> np.ndarray:
    """The barrel's recoil before each round of a burst: each round kicks it up by ``kick_deg``, and it
    decays by exp(-rate t) until the next round."""
    decay = math.exp(-recovery_per_s * period_s)
    climb = np.zeros(rounds)
    for k in range(1, rounds):
        climb[k] = (climb[k - 1] + math.radians(kick_deg)) * decay
    return climb


def test_with_the_rules_off_the_impacts_climb_with_the_recoil():
    climbs = []
    for kick in (0.8, 1.6):
        episodes, rec = _range(rules=False, distances=(25.0,), spread_deg=0.0, recoil_pitch_deg=kick)
        for shots in rec.shots:
            pitch = _pitch(shots)
            assert pitch - pitch[0] == pytest.approx(_recoil_climb(len(pitch), kick), abs=1e-5)
            offsets = impact_offsets(shots[:, 0:3], shots[:, 3:6], shots[:, 7:10])
            assert np.all(np.diff(offsets[:10, 1]) > 0)  # the burst's rounds land higher and higher ...
            climbs.append(offsets[-1, 1] - offsets[0, 1])  # ... up to where kick and recovery balance
            # sideways the kick is uniform in +-0.35 degrees a round, decaying the same way
            bound = math.radians(0.35) * sum(math.exp(-0.6 * j) for j in range(1, 40))
            d = shots[:, 3:6] - shots[:, 0:3]
            yaw = np.arctan2(d[:, 1], d[:, 0])  # the shooter faces east: yaw 0
            assert np.abs(yaw).max() <= bound and np.abs(yaw).max() > 0
    assert climbs[2] == pytest.approx(2 * climbs[0], rel=0.02)  # twice the kick, twice the climb
    # without recoil and spread every round lands on the same spot
    _, rec = _range(rules=False, distances=(25.0,), spread_deg=0.0, recoil_pitch_deg=0.0, recoil_yaw_deg=0.0)
    offsets = impact_offsets(rec.shots[0][:, 0:3], rec.shots[0][:, 3:6], rec.shots[0][:, 7:10])
    assert np.ptp(offsets, axis=0) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_with_the_rules_off_the_rifles_spread_scatters_round_the_recoil():
    episodes, rec = _range(rules=False, distances=(25.0,))
    for shots in rec.shots:
        pitch = _pitch(shots)
        deviation = (pitch - pitch[0]) - _recoil_climb(len(pitch), 0.8)
        # the first round scatters too, so two spread cones (1.2 degrees standing still) bound the difference
        assert np.abs(deviation).max() <= 2 * math.radians(1.2) + 1e-6
        assert np.abs(deviation).max() > 0.1 * math.radians(1.2)


def test_range_episodes_put_the_player_at_the_centre_facing_the_target_from_both_slots():
    arena = range_arena(make_config(), 100)
    assert arena.terrain == "flat" and arena.max_steps == 100 and arena.combatant.max_health >= 1e9
    episodes = range_episodes(arena, [10.0, 30.0], 2, seed=5)
    assert [(range_distance(e), e.side_a) for e in episodes] == [(10.0, 0), (10.0, 1), (30.0, 0), (30.0, 1)]
    second = episodes[1]
    assert second.options["spawn"][second.side_a] == (500.0, 200.0, 0.0)
    assert second.options["spawn"][0] == (510.0, 200.0, math.pi)
    with pytest.raises(ValueError, match="paper.range_distances: 600 m does not fit a 1000 m wide map"):
        range_episodes(arena, [600.0], 1, seed=0)


def test_terrain_must_be_known_and_not_given_with_a_map_file():
    with pytest.raises(ValueError, match="terrain='hilly', expected 'generated' or 'settled' or 'flat'"):
        make_config(terrain="hilly")
    with pytest.raises(ValueError, match="terrain"):
        make_config(terrain="flat", map_file="some.npz")


def test_record_refuses_an_empty_list_of_episodes():
    with pytest.raises(ValueError, match="no episodes"):
        record(Trigger, static_target, make_config(), [])


def test_a_recording_can_keep_every_episode_as_a_replay_that_resimulates(tmp_path):
    from league.replay import Replay, resimulate

    arena = make_config({"map_size": [200.0, 160.0], "max_steps": 40})
    episodes = [MatchSpec(seed=s, side_a=s % 2, region=s % 8) for s in range(3)]
    rec = record(lambda: BTPlayer("bt_easy"), static_target, arena, episodes, lanes=2, replays=tmp_path)
    files = sorted(tmp_path.glob("match_*.npz"))
    assert len(files) == 3
    for path, match in zip(files, rec.results.outcomes):
        replay = Replay.load(path)
        assert replay.steps == match.length and replay.meta["seed"] == match.seed
        assert replay.meta["players"][match.side_a] == "bt_easy"  # the measured player on its own agent
    again = resimulate(Replay.load(files[1]))
    assert (again.agents == Replay.load(files[1]).agents).all()
