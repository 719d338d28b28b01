"""python -m league.evaluate: any player, or every checkpoint of a run, against an opponent."""

import pytest
import torch
from omegaconf import OmegaConf
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from envs import make_config
from league import evaluate
from league.evaluate import describe, main
from league.match import DRAW, LOSS, WIN, MatchOutcome, MatchResults
from league.train.checkpoints import save_checkpoint
from league.train.config import TrainConfig
from models.config import load_model_config
from models.policy import build_policy

SMALL = ["--map-size", "200", "160", "--max-steps", "60"]


def test_a_player_against_an_opponent_prints_the_record_and_its_interval(capsys):
    main(["bt_easy", "--opponent", "bt_static", "--matches", "4", *SMALL])
    out = capsys.readouterr().out
    assert "bt_easy vs bt_static: " in out and "over 4 matches" in out and "95% interval" in out


def test_every_checkpoint_of_a_run_gives_a_point_of_the_curve_drawn_into_the_runs_tensorboard(tmp_path, capsys):
    config = TrainConfig()
    config.model = load_model_config("small")
    (tmp_path / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(config)))
    torch.manual_seed(0)
    networks = build_policy(config.model).networks
    for updates, frames in ((1, 256), (2, 512)):
        state = {"networks": networks.state_dict(), "counters": {"frames": frames, "updates": updates}}
        save_checkpoint(tmp_path / "checkpoints", state, updates, keep=5)
    main([str(tmp_path), "--opponent", "bt_static", "--matches", "2", "--plot", str(tmp_path / "curve.png"),
          *SMALL])
    out = capsys.readouterr().out
    assert "at 256 frames" in out and "at 512 frames" in out
    assert (tmp_path / "curve.png").stat().st_size > 1000
    events = EventAccumulator(str(tmp_path / "tensorboard"))
    events.Reload()
    assert [image.step for image in events.Images("eval/score_vs_bt_static")] == [512]  # the figure in tensorboard


def test_a_run_is_evaluated_in_the_arena_it_trained_in(tmp_path, monkeypatch):
    config = TrainConfig()
    config.model = load_model_config("small")
    config.env = make_config(map_size=(200.0, 160.0), max_steps=80, nsrl={"navmesh": False, "shooting_rules": False})
    config.league.opponent_nsrl = False
    (tmp_path / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(config)))
    save_checkpoint(tmp_path / "checkpoints", {"networks": build_policy(config.model).networks.state_dict(),
                                               "counters": {"frames": 256, "updates": 1}}, 1, keep=5)
    arenas = []
    monkeypatch.setattr(evaluate, "play_matches",
                        lambda a, b, seeds, arena, opponent_nsrl, **k: arenas.append((arena, opponent_nsrl)) or
                        _results(1, 0, 0))
    main([str(tmp_path), "--matches", "1"])
    main([str(tmp_path), "--matches", "1", "--max-steps", "40"])
    # ... and the BT opponent gets the NSRL rules only if it had them in training (league.opponent_nsrl)
    assert [(a.map_size, a.max_steps, a.nsrl.navmesh, a.nsrl.shooting_rules, rules) for a, rules in arenas] == [
        ((200.0, 160.0), 80, False, False, False), ((200.0, 160.0), 40, False, False, False)]


def _small_run(run_dir):
    """A run of the small network in a small pure-RL arena: a checkpoint and a league snapshot."""
    from models.snapshots import save_policy_weights

    config = TrainConfig()
    config.model = load_model_config("small")
    config.env = make_config(map_size=(200.0, 160.0), max_steps=80, nsrl={"navmesh": False, "shooting_rules": False})
    config.league.opponent_nsrl = False
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(config)))
    networks = build_policy(config.model).networks
    checkpoint = save_checkpoint(run_dir / "checkpoints", {"networks": networks.state_dict(), "learner": {},
                                                           "counters": {"frames": 256, "updates": 1}, "rng": {}}, 1, 5)
    (run_dir / "snapshots").mkdir()
    save_policy_weights(networks, run_dir / "snapshots" / "snap-1.pt")
    return {"run": run_dir, "checkpoint": checkpoint, "snapshot": run_dir / "snapshots" / "snap-1.pt"}


@pytest.mark.parametrize("named_by", ["run", "checkpoint", "snapshot"])
def test_a_policy_player_from_a_run_has_its_sizes_and_plays_in_its_arena(tmp_path, monkeypatch, named_by):
    from league.players import make_player_factory

    spec = f"policy:{_small_run(tmp_path / 'run')[named_by]}"
    assert make_player_factory(spec)().frozen.policy.config == load_model_config("small")
    arenas = []
    monkeypatch.setattr(evaluate, "play_matches",
                        lambda a, b, seeds, arena, opponent_nsrl, **k: arenas.append((arena, opponent_nsrl)) or
                        _results(1, 0, 0))
    main([spec, "--matches", "1"])
    main([spec, "--matches", "1", "--max-steps", "40"])  # told otherwise
    # ... and the BT opponent gets the NSRL rules only if it had them in training (league.opponent_nsrl)
    assert [(a.map_size, a.max_steps, a.nsrl.navmesh, a.nsrl.shooting_rules, rules) for a, rules in arenas] == [
        ((200.0, 160.0), 80, False, False, False), ((200.0, 160.0), 40, False, False, False)]


def test_a_policy_player_that_names_nothing_is_refused_saying_what_was_expected(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([f"policy:{tmp_path / 'nowhere'}"])
    assert "no such file or run directory; expected a run directory, a checkpoint" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([f"policy:{tmp_path}"])  # a directory that is no run
    assert "is not a training run" in capsys.readouterr().err


def test_a_directory_that_is_not_a_run_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="is not a training run: it has no config.yaml"):
        main([str(tmp_path)])


def _results(wins: int, draws: int, losses: int) -> MatchResults:
    outcomes = [WIN] * wins + [DRAW] * draws + [LOSS] * losses
    return MatchResults(tuple(MatchOutcome(index=i, seed=i, region=0, players=("p", "q"), side_a=0, outcome=w,
                                           length=1, shots=(0, 0), hits=(0, 0)) for i, w in enumerate(outcomes)))


def test_the_printed_interval_is_the_wilson_interval_of_a_known_binomial_case():
    # 9 successes in 10: the Wilson 95% interval is 0.5958-0.9821 (a draw counts half: 8 wins and 2 draws)
    assert "score 90.0% (95% interval 59.6-98.2%)" in describe("p", _results(9, 0, 1))
    assert "score 90.0% (95% interval 59.6-98.2%)" in describe("p", _results(8, 2, 0))
    assert "score 50.0% (95% interval 40.4-59.6%)" in describe("p", _results(50, 0, 50))
