"""The training program's config (conf/, league/train/config.py): every group and
experiment composes into a checked TrainConfig, scale shrinks any experiment,
and bad keys or values stop the run with a message naming them."""

from __future__ import annotations

import dataclasses

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from league.train.config import ConfigError, TrainConfig, register_schema, to_train_config

CONF = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("algo", "collector", "league", "logger", "scale", "env", "model")
register_schema()
OmegaConf.register_new_resolver("resume_or", lambda resume, fresh: resume if resume else fresh, replace=True)


def _compose(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def test_the_default_config_composes_into_a_checked_train_config():
    config = to_train_config(_compose())
    assert isinstance(config, TrainConfig)
    assert config.env.map_size == (1000.0, 400.0) and config.scale == "full" and config.experiment == "default"
    assert config.frames_per_batch == 2 * 16 * 128


@pytest.mark.parametrize("group,option", [(g, o) for g in GROUPS for o in _options(g)])
def test_every_option_of_every_group_composes(group, option):
    config = to_train_config(_compose(f"{group}={option}"))
    assert isinstance(config, TrainConfig)


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_every_experiment_composes_and_names_itself(experiment):
    config = to_train_config(_compose(f"+experiment={experiment}"))
    assert config.experiment == experiment


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_scale_smoke_shrinks_every_experiment(experiment):
    full = to_train_config(_compose(f"+experiment={experiment}"))
    smoke = to_train_config(_compose(f"+experiment={experiment}", "scale=smoke"))
    assert smoke.scale == "smoke"
    assert smoke.collector.total_frames <= 4096 and smoke.collector.workers <= 1
    assert smoke.env.max_steps <= 300
    # What the run is about is kept; only sizes shrink (the evaluation rounds and calibration among them).
    sizes = ("eval_matches", "snapshot_eval_matches", "calibration_matches")
    assert all(getattr(smoke.league, key) <= getattr(full.league, key) for key in sizes)
    assert dataclasses.replace(smoke.league, **{key: getattr(full.league, key) for key in sizes}) == full.league
    assert smoke.model == full.model


def test_the_smoke_experiment_is_the_default_setup_at_smoke_scale():
    a = OmegaConf.to_container(_compose("+experiment=smoke"))
    b = OmegaConf.to_container(_compose("scale=smoke"))
    a.pop("experiment"), b.pop("experiment")
    assert a == b


def test_a_misspelt_key_is_an_error_naming_it():
    with pytest.raises(Exception, match="lstm_sise"):
        _compose("model.lstm_sise=64")
    with pytest.raises(ConfigError, match="stepz_per_batch"):  # "+" adds past the schema: caught after
        to_train_config(_compose("+collector.stepz_per_batch=64"))


def test_a_value_of_the_wrong_type_is_an_error_naming_the_key():
    with pytest.raises(Exception, match="collector.lanes"):
        _compose("collector.lanes=many")
    with pytest.raises(Exception, match="algo.epochs"):
        _compose("algo.epochs=2.5")


@pytest.mark.parametrize("override,key", [
    ("algo.minibatch_size=100", "algo.minibatch_size"),
    ("algo.gamma=1.5", "algo.gamma"),
    ("league.opponents=[{kind: mirorr}]", "league.opponents[0].kind"),
    ("league.opponents=[{kind: snapshot, name: /no/such/file.pt}]", "league.opponents[0].name"),
    ("league.opponents=[{kind: bt, name: bt_impossible}]", "league.opponents[0].name"),
    ("collector.total_frames=10", "collector.total_frames"),
    ("env.max_steps=0", "max_steps"),
    ("model.lidar_channels=[4,4,4,4,4]", "lidar_channels"),
    ("device=tpu", "device"),
    ("algo.mode=impala", "algo.mode"),
    ("algo.vtrace_c_clip=0", "algo.vtrace_c_clip=0"),
    ("algo.vtrace_rho_clip=0", "algo.vtrace_rho_clip=0"),
    ("algo.vtrace_lambda=0", "algo.vtrace_lambda=0"),
    ("algo.vtrace_lambda=1.5", "algo.vtrace_lambda=1.5"),
    ("algo.lr_final=-1", "algo.lr_final=-1"),
    ("algo.lr=0", "algo.lr=0"),
    (("collector.backend=ray", "collector.ray_cpus_per_worker=0"), "collector.ray_cpus_per_worker=0"),
    (("collector.backend=ray", "collector.ray_num_cpus=-1"), "collector.ray_num_cpus=-1"),
    ("league.bt=-0.5", "league.bt=-0.5"),
    ("league.pfsp_weighting=steep", "league.pfsp_weighting='steep'"),
    ("collector.backend=slurm", "collector.backend"),
    ("collector.worker_nice=-5", "collector.worker_nice=-5"),
    ("collector.worker_nice=20", "collector.worker_nice=20"),
    (("collector.workers=0", "algo.mode=async"), "collector.workers"),
    (("collector.workers=0", "collector.backend=ray"), "collector.workers"),
    ("+algo.entropy_head_coeffs.trigger=2.0", "algo.entropy_head_coeffs"),
    ("algo.entropy_head_coeffs.fire=-1", "algo.entropy_head_coeffs"),
    ("algo.advantage_norm=epoch", "algo.advantage_norm"),
    ("algo.entropy_coeff=-0.01", "algo.entropy_coeff"),
])
def test_a_value_out_of_range_is_a_config_error_naming_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        to_train_config(_compose(*(override if isinstance(override, tuple) else (override,))))


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has a GPU")
def test_asking_for_a_gpu_where_there_is_none_is_a_config_error():
    with pytest.raises(ConfigError, match="device='cuda'.*torch sees none"):
        to_train_config(_compose("device=cuda"))


# The conf/ files repeat values of the schemas (league.train.config.TrainConfig and the dataclasses it
# holds), which is what lets their comments explain every key where it is set. A repeat must agree
# with the schema, or the yaml silently overrides a changed default; these tests hold the two together.
#
# Each group's default option (conf/config.yaml's defaults list) is a commented copy of its schema's
# defaults, and so is the league source's base option that bt_curriculum and curriculum build on.
SCHEMA_COPIES = ("env/default", "model/default", "algo/impala", "collector/default", "league/mirror", "logger/default",
                 "league/league")
# Where one of them differs from the schema's default on purpose, "group/option.yaml: key": why.
DELIBERATE_DIFFERENCES = {
    "league/league.yaml: source": "the option's purpose: matchmaking over the run's league store",
}
# Keys that another option sets to the value it already has from what it is laid on (its base option, or
# the schema), as "group/option.yaml: key": spelt out for their comments, not to change anything.
DOCUMENTED_REPEATS = {
    "model/small.yaml": {"action_rules"},  # every model file names every key (tests/test_models.py)
    "collector/ray.yaml": {"ray_address", "ray_num_cpus", "ray_cpus_per_worker"},
    "league/bt_curriculum.yaml": {"curriculum_threshold", "curriculum_demote_below", "eval_every",
                                  "min_evaluations", "eval_matches"},
    "league/curriculum.yaml": {"min_evaluations", "eval_matches"},
    **{f"league/{name}.yaml": {"source", "regions"} for name in ("bt_easy", "easy", "mirror", "mixed", "random")},
}
SCHEMA_GROUPS = ("env", "model", "algo", "collector", "league", "logger")


def _flat(values: dict, prefix: str = "") -> dict:
    """Nested mappings as dotted keys (lists stay whole: a list option replaces the list)."""
    out = {}
    for key, value in values.items():
        if isinstance(value, dict) and value:
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def _option(group: str, option: str) -> tuple[dict, dict]:
    """(the keys the option file sets, as it reads them; what it is laid on: its base option or the schema)."""
    schema = OmegaConf.structured(TrainConfig)[group]
    raw = OmegaConf.to_container(OmegaConf.load(CONF / group / f"{option}.yaml"))
    bases = [b for b in raw.pop("defaults", []) if b != "_self_"]
    under = schema
    if bases:
        with initialize_config_dir(config_dir=str(CONF / group), version_base="1.3"):
            under = OmegaConf.merge(schema, compose(config_name=bases[0]))
    laid = _flat(OmegaConf.to_container(OmegaConf.merge(under, raw)))
    return {key: laid[key] for key in _flat(raw)}, _flat(OmegaConf.to_container(under))


def _default_options() -> dict[str, str]:
    entries = OmegaConf.to_container(OmegaConf.load(CONF / "config.yaml"))["defaults"]
    return {group: option for entry in entries if isinstance(entry, dict) for group, option in entry.items()}


def test_the_default_options_are_the_schema_copies():
    assert {f"{group}/{option}" for group, option in _default_options().items() if group in SCHEMA_GROUPS} \
        <= set(SCHEMA_COPIES)


@pytest.mark.parametrize("path", SCHEMA_COPIES)
def test_a_schema_copy_holds_the_schemas_defaults(path):
    """Every value the option sets is the schema's default, or a deliberate difference listed above."""
    sets, schema = _option(*path.split("/"))
    differences = {f"{path}.yaml: {key}": (value, schema[key]) for key, value in sets.items() if value != schema[key]}
    assert set(differences) == {k for k in DELIBERATE_DIFFERENCES if k.startswith(f"{path}.yaml: ")}, \
        f"conf/{path}.yaml differs from the schema's defaults (yaml, schema): {differences}"


def test_the_programs_own_keys_in_config_yaml_are_the_schemas_defaults():
    top = OmegaConf.to_container(OmegaConf.load(CONF / "config.yaml"))
    defaults = dataclasses.asdict(TrainConfig())
    own = {key: value for key, value in top.items() if key not in ("defaults", "hydra")}
    assert own == {key: defaults[key] for key in own}
    composed = to_train_config(_compose())
    assert all(getattr(composed, group) == getattr(TrainConfig(), group) for group in SCHEMA_GROUPS if group != "env")
    assert dataclasses.asdict(composed.env) == dataclasses.asdict(TrainConfig().env)


@pytest.mark.parametrize("path", [f"{g}/{p.stem}" for g in SCHEMA_GROUPS for p in sorted((CONF / g).glob("*.yaml"))])
def test_an_option_sets_only_what_it_changes_or_a_documented_repeat(path):
    if path in SCHEMA_COPIES:
        return  # a whole commented copy of the schema's defaults, held to them above
    sets, under = _option(*path.split("/"))
    repeats = {key for key, value in sets.items() if key in under and value == under[key]}
    assert repeats == DOCUMENTED_REPEATS.get(f"{path}.yaml", set()), \
        f"conf/{path}.yaml sets keys to the values they already have: {sorted(repeats)}"


def test_per_head_entropy_multipliers_merge_by_head_on_the_command_line():
    config = to_train_config(_compose("+algo.entropy_head_coeffs.lean=2.0"))
    assert config.algo.entropy_head_coeffs == {"fire": 3.0, "lean": 2.0}
    assert to_train_config(_compose("algo.entropy_head_coeffs.fire=1.0")).algo.entropy_head_coeffs == {"fire": 1.0}


@pytest.mark.parametrize("overrides, setup", [
    # the default: async PPO, two niced workers of 32 lanes, V-trace's lambda 0.95 (README, "Which mode learns fastest")
    ((), ("async", 1, 0.95, 2, 32, 10)),
    (("algo=ppo", "collector=sync"), ("sync", 2, 0.95, 2, 16, 0)),
    # quickstart and nsrl_vs_rl keep the setups their goals were measured with
    (("+experiment=quickstart",), ("async", 4, 1.0, 1, 32, 0)),
    (("+experiment=nsrl_vs_rl",), ("sync", 4, 0.95, 2, 16, 0)),
])
def test_each_setup_trains_in_the_mode_it_was_measured_in(overrides, setup):
    config = to_train_config(_compose(*overrides))
    a, c = config.algo, config.collector
    assert (a.mode, a.epochs, a.vtrace_lambda, c.workers, c.lanes, c.worker_nice) == setup
