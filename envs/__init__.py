"""The arena: map, simulation core, perception and the PettingZoo env.

    from envs import parallel_env
    env = parallel_env(map_size=(200, 160), max_steps=600)
"""

from envs.config import ArenaConfig, make_config
from envs.parallel_env import AGENTS, ArenaParallelEnv, parallel_env

__all__ = ["AGENTS", "ArenaConfig", "ArenaParallelEnv", "make_config", "parallel_env"]
