# Collection (schema: league.train.config.CollectorConfig), the default: two workers of 32 lanes,
# niced, play while the learner learns (algo.mode=async). The learner runs first whenever it has
# work and the workers take every cycle it leaves: 3,340-3,490 agent-steps/s end to end on the
# paper's map on 2 cores, against synchronous PPO's 1,400-1,800 (README, "Speed"). A batch is one
# worker's lanes * steps_per_batch frames (algo.mode=sync: every worker's); a frame is one step of
# one match.
workers: 2                # TorchRL collector workers (processes, or Ray actors); 0: in the learner process (sync only)
lanes: 32                 # matches per worker, side by side
steps_per_batch: 128      # steps of every lane per batch
worker_nice: 10           # niceness added to each worker process: the learner runs first
total_frames: 200000000   # the run's length in frames
backend: process          # process: worker processes here; ray: Ray actors (conf/collector/ray.yaml)
ray_address: null
ray_num_cpus: 0
ray_cpus_per_worker: 1.0
