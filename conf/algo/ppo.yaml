# Synchronous recurrent PPO with GAE (schema: league.train.config.AlgoConfig): collection waits for
# learning and learning for collection, every batch on policy. With collector=sync (2 workers x 16
# lanes) it is the setup nsrl_vs_rl trains with (through algo=fast); collector.workers=0 collects in
# the learner process.
defaults:
  - impala
  - _self_

mode: sync
epochs: 2                # passes over each batch
