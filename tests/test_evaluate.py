"""python -m league.evaluate: any player, or every checkpoint of a run, against an opponent."""

import pytest
import torch
from omegaconf import OmegaConf

from envs import make_config
from league import evaluate
from league.evaluate import describe, main
from league.match import A, B, DRAW, MatchRecord, MatchResults
from league.train.checkpoints import save_checkpoint
from league.train.config import TrainConfig
from models.config import load_model_config
from models.policy import build_policy

SMALL = ["--map-size", "200", "160", "--max-steps", "60"]


def test_a_player_against_an_opponent_prints_the_record_and_its_interval(capsys):
    main(["bt_easy", "--opponent", "bt_static", "--matches", "4", *SMALL])
    out = capsys.readouterr().out
    assert "bt_easy vs bt_static: " in out and "over 4 matches" in out and "95% interval" in out


def test_every_checkpoint_of_a_run_gives_a_point_of_the_curve(tmp_path, capsys):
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


def test_a_run_is_evaluated_in_the_arena_it_trained_in(tmp_path, monkeypatch):
    config = TrainConfig()
    config.model = load_model_config("small")
    config.env = make_config(map_size=(200.0, 160.0), max_steps=80, nsrl={"navmesh": False, "shooting_rules": False})
    (tmp_path / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(config)))
    save_checkpoint(tmp_path / "checkpoints", {"networks": build_policy(config.model).networks.state_dict(),
                                               "counters": {"frames": 256, "updates": 1}}, 1, keep=5)
    arenas = []
    monkeypatch.setattr(evaluate, "play_matches",
                        lambda a, b, seeds, config, replays: arenas.append(config) or _results(1, 0, 0))
    main([str(tmp_path), "--matches", "1"])
    main([str(tmp_path), "--matches", "1", "--max-steps", "40"])
    assert [(a.map_size, a.max_steps, a.nsrl.navmesh, a.nsrl.shooting_rules) for a in arenas] == [
        ((200.0, 160.0), 80, False, False), ((200.0, 160.0), 40, False, False)]


def test_a_directory_that_is_not_a_run_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="is not a training run: it has no config.yaml"):
        main([str(tmp_path)])


def _results(wins: int, draws: int, losses: int) -> MatchResults:
    winners = [A] * wins + [DRAW] * draws + [B] * losses
    return MatchResults(tuple(MatchRecord(index=i, seed=i, region=0, players=("p", "q"), side_a=0, winner=w, length=1,
                                          shots=(0, 0), hits=(0, 0)) for i, w in enumerate(winners)))


def test_the_printed_interval_is_the_wilson_interval_of_a_known_binomial_case():
    # 9 successes in 10: the Wilson 95% interval is 0.5958-0.9821 (a draw counts half: 8 wins and 2 draws)
    assert "score 90.0% (95% interval 59.6-98.2%)" in describe("p", _results(9, 0, 1))
    assert "score 90.0% (95% interval 59.6-98.2%)" in describe("p", _results(8, 2, 0))
    assert "score 50.0% (95% interval 40.4-59.6%)" in describe("p", _results(50, 0, 50))
