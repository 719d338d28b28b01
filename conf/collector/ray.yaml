# Collection on a Ray cluster (schema: league.train.config.CollectorConfig): TorchRL's
# RayCollector, one Ray actor per worker. Needs `pip install -e '.[ray]'`. The same experiment
# files run here or on a cluster: `collector=ray collector.ray_address=auto` on a node of a
# running cluster (README: "Scaling out"). The run directory must be on a file system every
# node sees (the league's workers read RUN_DIR/league.db and the snapshots).
defaults:
  - default
  - _self_

backend: ray
ray_address: null         # null: a local Ray instance for the run; auto; or ray://HEAD:10001
ray_num_cpus: 0           # the local instance's CPUs (0: every core)
ray_cpus_per_worker: 1.0  # CPUs Ray reserves per worker
