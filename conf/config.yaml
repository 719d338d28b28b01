# The training program: python -m league.run [+experiment=NAME] [scale=smoke] [GROUP=OPTION] [KEY=VALUE]
#
# Schema: league.train.config.TrainConfig (registered as train_schema): a misspelt key or a
# value of the wrong type stops the run at start, naming the key.
#
# Override order, later wins:
#   train_schema < the groups below < this file < scale (conf/scale/) < +experiment (appended last)
#   < command line.
# Experiments (conf/experiment/) change groups with `override /GROUP: OPTION` and set what the
# run is about; sizes belong to the groups and to scale, so `scale=smoke` shrinks any experiment.
defaults:
  - train_schema
  - env: default         # envs.config.ArenaConfig
  - model: default       # models.config.ModelConfig
  - algo: impala         # league.train.config.AlgoConfig (async PPO with V-trace; ppo: synchronous)
  - collector: default   # league.train.config.CollectorConfig (2 niced workers x 32 lanes; sync: 2 x 16)
  - league: mirror       # league.train.config.LeagueConfig
  - logger: default      # league.train.config.LoggerConfig
  - _self_
  - scale: full          # full (the sizes above) or smoke (a run of under 2 minutes)

experiment: default
seed: 0
device: cpu        # the learner's device: cpu, cuda or cuda:N; collection stays on the CPU
threads: 1         # torch threads of the learner process (0: one per CPU core); see TrainConfig.threads
time_limit_minutes: 0.0  # stop with a checkpoint after this many minutes of training (0: none)
resume: null       # a run directory to continue (collector.total_frames=N beside it raises the budget)
init_from: null    # start from trained weights: a run directory (its newest checkpoint), a checkpoint or a snapshot

hydra:
  run:
    dir: ${resume_or:${resume},outputs/${experiment}/${now:%Y-%m-%d_%H-%M-%S}}
  job:
    chdir: false
