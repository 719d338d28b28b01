# @package _global_
# Any experiment in under 2 minutes on 2 cores: the same arena rules, opponents and network,
# short matches, small batches, a handful of updates; a checkpoint every 15 seconds.
scale: smoke
env:
  max_steps: 200
collector:
  workers: 1
  lanes: 4
  steps_per_batch: 64
  total_frames: 2560
algo:
  minibatch_size: 256
league:
  eval_matches: 8         # bt_curriculum's evaluation rounds
  snapshot_eval_matches: 4  # each snapshot against each BT level
  calibration_matches: 8  # per pair of BT levels, before training
logger:
  console_every: 1
  checkpoint_seconds: 15
paper:                    # the measurements of +experiment=nsrl_vs_rl, a few matches each
  curve_points: 2
  eval_matches: 8
  eval_lanes: 8
  coverage_matches: 4
  coverage_max_steps: 200
  range_distances: [10.0, 40.0]
  range_episodes: 2
  range_steps: 60
