# Collection (schema: league.train.config.CollectorConfig). A batch is
# workers * lanes * steps_per_batch frames (algo.mode=async: one worker's lanes * steps_per_batch);
# a frame is one step of one match.
workers: 2                # TorchRL collector workers (processes, or Ray actors); 0: in the learner process
lanes: 16                 # matches per worker, side by side
steps_per_batch: 128      # steps of every lane per batch
worker_nice: 0            # niceness added to each worker process: >0 lets the learner run first
total_frames: 200000000   # the run's length in frames
backend: process          # process: worker processes here; ray: Ray actors (conf/collector/ray.yaml)
ray_address: null
ray_num_cpus: 0
ray_cpus_per_worker: 1.0
