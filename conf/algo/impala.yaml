# Recurrent PPO, IMPALA-style asynchronous (schema: league.train.config.AlgoConfig; every key
# documented there), the default: the collector's workers go on playing with the last weights
# they received while the learner learns, and V-trace corrects the gap between the weights that
# acted and the learner's (speed/policy_lag in tensorboard). On the paper's map on 2 cores it
# learned as fast as synchronous PPO (conf/algo/ppo.yaml) on 1.4-1.5 times its frames (README,
# "Which mode learns fastest").
gamma: 0.995             # discount per 0.1 s decision
gae_lambda: 0.95         # GAE's lambda (algo=ppo); V-trace's is vtrace_lambda
clip_epsilon: 0.2
entropy_coeff: 0.01      # base weight of each head's entropy bonus
entropy_head_coeffs:     # multipliers of entropy_coeff by head (envs.spaces.HEAD_NAMES; 1 for the others)
  fire: 3.0              # 2 values, legal on few steps: under one shared weight its entropy collapsed
entropy_normalized: true # each head's entropy over log(its legal values at the step): all heads on 0..1
critic_coeff: 0.5
loss_critic_type: smooth_l1
epochs: 1                # passes over each batch: with collection alongside, the learner is the limit,
                         # and a second pass over older data buys less than a fresh batch
minibatch_size: 2048     # learner steps per minibatch, whole sequences
sequence_length: 32      # LSTM unroll; each sequence starts from its stored state
advantage_norm: minibatch  # standardise advantages per minibatch (valid steps), batch, or none
normalize_returns: true  # rewards over a running std of the discounted return (Gymnasium/SB3 style)
lr: 3.0e-4
lr_schedule: linear      # constant, linear or cosine, lr -> lr_final over collector.total_frames
lr_final: 3.0e-5
adam_eps: 1.0e-5
max_grad_norm: 0.5
shared_trunk: true       # the critic reads the actor's LSTM features (one trunk pass per minibatch)
mode: async              # sync: conf/algo/ppo.yaml
vtrace_rho_clip: 1.0     # rho bar: clip of the importance weight in the TD target
vtrace_c_clip: 1.0       # c bar: clip in the trace
# lambda of the trace, c_t = lambda min(c bar, pi/mu); 1 is IMPALA's plain V-trace, whose lambda = 1
# returns over 5-minute matches the critic fitted poorly: 25 min of selfplay with two niced workers won
# 1% against bt_easy with 1, 63.5% with 0.95 (README, "Which mode learns fastest")
vtrace_lambda: 0.95
