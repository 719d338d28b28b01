# Collection (schema: league.train.config.CollectorConfig). A batch is
# max(workers, 1) * lanes * steps_per_batch frames; a frame is one step of one match.
workers: 2                # TorchRL collector worker processes, synchronous; 0: in the learner process
lanes: 16                 # matches per worker, side by side
steps_per_batch: 128      # steps of every lane per batch
total_frames: 200000000   # the run's length in frames
