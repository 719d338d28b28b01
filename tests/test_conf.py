"""The env config group composes into a valid ArenaConfig."""

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from envs import make_config, parallel_env

CONF = Path(__file__).resolve().parents[1] / "conf"


@pytest.mark.parametrize("name", ["default", "small"])
def test_env_group_composes_into_the_typed_config(name):
    with initialize_config_dir(config_dir=str(CONF / "env"), version_base="1.3"):
        cfg = compose(config_name=name)
    config = make_config(OmegaConf.to_container(cfg, resolve=True))
    assert config.rewards.draw == -25.0
    if name == "small":
        assert config.map_size == (200.0, 160.0)
        env = parallel_env(config=config)
        env.reset(seed=0)
