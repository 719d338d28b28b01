# Recurrent PPO (schema: league.train.config.AlgoConfig; every key documented there).
gamma: 0.995             # discount per 0.1 s decision
gae_lambda: 0.95
clip_epsilon: 0.2
entropy_coeff: 0.01      # base weight of each head's entropy bonus
entropy_head_coeffs:     # multipliers of entropy_coeff by head (envs.spaces.HEAD_NAMES; 1 for the others)
  fire: 3.0              # 2 values, legal on few steps: under one shared weight its entropy collapsed
entropy_normalized: true # each head's entropy over log(its legal values at the step): all heads on 0..1
critic_coeff: 0.5
loss_critic_type: smooth_l1
epochs: 2                # passes over each batch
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
