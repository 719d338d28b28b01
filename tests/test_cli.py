"""Every command line as a newcomer meets it (issue 18), each run as a subprocess: ``--help`` names
the program as it is started and says what it takes, a typo gets an error naming it and the nearest
right name, and a command ends by saying what it made and what comes next."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from league.cli import EXPERIMENTS, TRAIN_GROUPS, check_train_overrides, group_options
from league.train.checkpoints import list_checkpoints, read_checkpoint

ROOT = Path(__file__).resolve().parents[1]
# 768 frames in 3 updates of 256, collected in the learner process: no worker to start
SMOKE = ("+experiment=smoke", "model=small", "algo=ppo", "collector.workers=0", "collector.total_frames=768")


def _run(module: str, *args: str, timeout: float = 240) -> tuple[int, str]:
    """Exit code and everything printed, stdout and stderr together."""
    result = subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, timeout=timeout)
    return result.returncode, result.stdout


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> tuple[Path, str]:
    """A finished smoke run of the small network, and what it printed."""
    run_dir = tmp_path_factory.mktemp("cli") / "run"
    code, output = _run("league.run", *SMOKE, f"hydra.run.dir={run_dir}")
    assert code == 0, output[-3000:]
    return run_dir, output


# -- python -m league.run ----------------------------------------------------------------------------

def test_league_run_help_is_a_short_usage_of_experiments_groups_and_examples():
    code, output = _run("league.run", "--help")
    assert code == 0
    assert output.startswith("usage: python -m league.run ") and len(output.splitlines()) < 50
    for name in EXPERIMENTS:
        assert f"  {name} " in output
    for group in TRAIN_GROUPS:
        assert f"  {group} " in output and ", ".join(group_options(group)) in output
    assert output.count("\n  python -m league.run +experiment=") == 3
    assert "python -m league.run [overrides] --cfg job" in output


def test_every_experiment_file_has_its_line_in_the_help():
    assert sorted(EXPERIMENTS) == group_options("experiment")


@pytest.mark.parametrize("override,named", [
    ("algo.clip_epsilom=0.1", "algo has no key `clip_epsilom` (did you mean `clip_epsilon`?)"),
    ("+algo.clip_epsilom=0.1", "algo has no key `clip_epsilom` (did you mean `clip_epsilon`?)"),
    ("collector.lane=8", "collector has no key `lane` (did you mean `lanes`?)"),
    ("env.nsrl.navmech=false", "env.nsrl has no key `navmech` (did you mean `navmesh`?)"),
    ("env=smal", "env has no option `smal` (did you mean `small`?); the options are default, quickstart, small"),
    ("+experiment=smok", "experiment has no option `smok` (did you mean `smoke`?)"),
])
def test_a_misspelt_key_or_option_is_named_with_its_nearest(override, named):
    assert named in check_train_overrides([override])


def test_keys_of_the_schema_free_dicts_lists_and_hydras_flags_pass_the_check():
    assert check_train_overrides(["algo.entropy_head_coeffs.fire=1.0", "league.opponents=[{kind: random}]",
                                  "env.nsrl.navmesh=false", "+experiment=smoke", "hydra.run.dir=/tmp/x",
                                  "--cfg", "job", "resume=/tmp/run"]) is None


@pytest.mark.parametrize("override,named", [
    ("algo.clip_epsilom=0.1", "algo has no key `clip_epsilom` (did you mean `clip_epsilon`?)"),
    ("env=smal", "env has no option `smal` (did you mean `small`?)"),
])
def test_a_misspelt_key_or_option_stops_the_program_before_it_makes_a_run_directory(tmp_path, override, named):
    code, output = _run("league.run", override, f"hydra.run.dir={tmp_path / 'run'}", timeout=60)
    assert code == 2
    assert f"config error: {override}: {named}" in output
    assert "To append to your config use" not in output  # hydra's hint, which fails as well
    assert not (tmp_path / "run").exists()


def test_a_config_error_found_after_hydra_removes_the_run_directory_it_made(tmp_path):
    experiment_dir = tmp_path / "outputs" / "smoke"
    code, output = _run("league.run", "+experiment=smoke", "algo.gamma=1.5", f"hydra.run.dir={experiment_dir / 'run'}",
                        timeout=60)
    assert code == 2
    assert "config error: algo.gamma=1.5, expected in (0, 1]" in output
    assert not experiment_dir.exists() and (tmp_path / "outputs").is_dir()


def test_a_finished_run_ends_with_its_directory_and_the_next_commands(trained_run):
    run_dir, output = trained_run
    closing = output[output.index("done: 768 frames, 3 updates"):]
    for line in (f"run directory: {run_dir}", f"tensorboard --logdir {run_dir}",
                 f"python -m league.evaluate policy:{run_dir} --opponent bt_easy",
                 f"python -m league.watch policy:{run_dir} --opponent bt_easy --out {run_dir}/match.mp4",
                 f"python -m league.export {run_dir} --out policy.onnx",
                 f"python -m league.run resume={run_dir} collector.total_frames=1536",
                 f"python -m league.run +experiment=smoke model=small algo=ppo collector.workers=0 "
                 f"collector.total_frames=768 init_from={run_dir}"):
        assert line in closing, closing
    assert "league.report" not in closing  # not a league run: no league.db


def test_resuming_a_finished_run_says_so_at_once_and_a_budget_with_other_changes_is_refused(trained_run, tmp_path):
    run_dir = shutil.copytree(trained_run[0], tmp_path / "run")
    before = list_checkpoints(run_dir / "checkpoints")
    code, output = _run("league.run", f"resume={run_dir}", timeout=60)
    assert code == 0, output[-3000:]
    assert f"{run_dir} is finished: 768 frames, 3 updates" in output
    assert f"resume={run_dir} collector.total_frames=1536" in output
    assert list_checkpoints(run_dir / "checkpoints") == before and "done:" not in output

    code, output = _run("league.run", f"resume={run_dir}", "collector.total_frames=6144", "algo.lr=0.1", timeout=60)
    assert code == 2 and "algo.lr: run has" in output  # the budget may change, nothing else
    assert OmegaConf.load(run_dir / "config.yaml").collector.total_frames == 768  # and a refusal changes nothing


@pytest.mark.slow
def test_a_raised_budget_on_resume_trains_on_and_is_kept_for_the_next_resume(trained_run, tmp_path):
    run_dir = shutil.copytree(trained_run[0], tmp_path / "run")
    code, output = _run("league.run", f"resume={run_dir}", "collector.total_frames=1280")
    assert code == 0, output[-3000:]
    final = read_checkpoint(list_checkpoints(run_dir / "checkpoints")[-1])["counters"]
    assert (final["frames"], final["updates"]) == (1280, 5)
    assert OmegaConf.load(run_dir / "config.yaml").collector.total_frames == 1280
    code, output = _run("league.run", f"resume={run_dir}", timeout=60)
    assert code == 0 and f"{run_dir} is finished: 1280 frames, 5 updates" in output


def test_a_new_run_starts_from_trained_weights_and_refuses_weights_of_another_size(trained_run, tmp_path):
    run_dir = trained_run[0]
    code, output = _run("league.run", *SMOKE[:-1], f"init_from={run_dir}", "collector.total_frames=256",
                        f"hydra.run.dir={tmp_path / 'warm'}")
    assert code == 0, output[-3000:]
    newest = list_checkpoints(run_dir / "checkpoints")[-1]
    assert f"weights from {newest} (init_from)" in output
    assert read_checkpoint(list_checkpoints(tmp_path / "warm" / "checkpoints")[-1])["counters"]["updates"] == 1

    code, output = _run("league.run", "+experiment=smoke", f"init_from={run_dir}", f"hydra.run.dir={tmp_path / 'x'}",
                        timeout=60)
    assert code == 2 and "init_from=" in output and "does not fit this network" in output
    assert not (tmp_path / "x").exists()


# -- python -m league.evaluate -----------------------------------------------------------------------

def test_league_evaluate_help_names_the_program_and_every_kind_of_opponent():
    code, output = _run("league.evaluate", "--help", timeout=60)
    assert code == 0 and output.startswith("usage: python -m league.evaluate ")
    for name in ("random", "bt_static", "bt_easy", "bt_medium", "bt_hard", "policy:<run dir|checkpoint|snapshot>",
                 "onnx:"):
        assert name in output


def test_league_evaluate_names_a_misspelt_opponent_or_option(trained_run):
    code, output = _run("league.evaluate", "bt_easy", "--opponent", "bt_eazy", timeout=60)
    assert code == 2 and "unknown player 'bt_eazy' (did you mean `bt_easy`?)" in output
    code, output = _run("league.evaluate", "bt_easy", "--matchs", "4", timeout=60)
    assert code == 2 and "unrecognized arguments: --matchs 4 (did you mean `--matches`?)" in output
    code, output = _run("league.evaluate", f"policy:{trained_run[0] / 'nowhere'}", timeout=60)
    assert code == 2 and "no such file or run directory" in output and "Traceback" not in output
    code, output = _run("league.evaluate", "bt_easy", "--lanes", "0", timeout=60)
    assert code == 2 and "--lanes must be at least 1" in output


def test_league_evaluate_plays_a_runs_newest_weights_in_the_runs_arena(trained_run):
    run_dir = trained_run[0]
    code, output = _run("league.evaluate", f"policy:{run_dir}", "--opponent", "bt_static", "--matches", "2")
    assert code == 0, output[-3000:]
    assert f"policy:{run_dir} vs bt_static: " in output and "over 2 matches" in output
    assert "in its run's arena: 1000 x 400 m, 200-step matches" in output  # scale=smoke's matches


# -- python -m league.report -------------------------------------------------------------------------

def test_league_report_help_and_a_directory_without_a_league(trained_run):
    code, output = _run("league.report", "--help", timeout=60)
    assert code == 0 and output.startswith("usage: python -m league.report ")
    code, output = _run("league.report", str(trained_run[0]), timeout=60)
    assert code == 2 and "league.db: no such league store (a league run writes RUN_DIR/league.db)" in output
    assert "Traceback" not in output


def test_league_report_ends_with_what_it_wrote_and_what_comes_next(tmp_path):
    from league.store import LeagueStore

    with LeagueStore(tmp_path / "league.db") as store:
        store.add_player("bt_easy", "bt", anchored_rating=800.0)
        store.add_player("learner", "learner")
        for i in range(12):
            store.record_match("learner", "bt_easy", float(i % 2), side_a=i % 2, region=i % 8, length=100, frames=i,
                               seed=i)
    code, output = _run("league.report", str(tmp_path), "--bootstrap", "10", timeout=60)
    assert code == 0, output[-3000:]
    assert f"wrote {tmp_path / 'leaderboard.md'}, {tmp_path / 'elo.png'} and {tmp_path / 'payoff.png'}" in output
    assert f"next: python -m league.evaluate policy:{tmp_path}" in output


# -- python -m league.export -------------------------------------------------------------------------

def test_league_export_help_and_a_typo():
    code, output = _run("league.export", "--help", timeout=60)
    assert code == 0 and output.startswith("usage: python -m league.export ")
    code, output = _run("league.export", "outputs/no-such-run", timeout=60)
    assert code != 0 and "no such file or run directory" in output and "Traceback" not in output


@pytest.mark.slow
def test_league_export_ends_with_what_it_wrote_and_how_to_play_it(trained_run, tmp_path):
    pytest.importorskip("onnxruntime")
    out = tmp_path / "policy.onnx"
    code, output = _run("league.export", str(trained_run[0]), "--out", str(out))
    assert code == 0, output[-3000:]
    assert f"wrote {out}" in output and f"next: python -m league.evaluate onnx:{out}" in output


# -- python -m envs ----------------------------------------------------------------------------------

def test_python_m_envs_help_a_typo_and_where_its_picture_went(tmp_path):
    code, output = _run("envs", "--help", timeout=60)
    assert code == 0 and output.startswith("usage: python -m envs ")
    code, output = _run("envs", "--matchs", "1", timeout=60)
    assert code == 2 and "unrecognized arguments: --matchs" in output
    picture = tmp_path / "arena.png"
    code, output = _run("envs", "--matches", "1", "--map-size", "200", "160", "--max-steps", "20", "--picture",
                        str(picture), timeout=120)
    assert code == 0, output[-3000:]
    assert f"wrote {picture}" in output and picture.stat().st_size > 1000
