"""Training: the match env and opponents (``match_env``, ``opponents``), TorchRL
collection (``collection``), recurrent PPO (``ppo``), checkpoints, metrics,
evaluation matches and the loop (``loop``); ``league/run.py`` is the program.
See ``docs/training.md``."""
