# Recurrent PPO (schema: league.train.config.AlgoConfig; every key documented there).
gamma: 0.995             # discount per 0.1 s decision
gae_lambda: 0.95
clip_epsilon: 0.2
entropy_coeff: 0.01      # on the sum of the nine heads' entropies
critic_coeff: 0.5
loss_critic_type: smooth_l1
epochs: 2                # passes over each batch
minibatch_size: 2048     # learner steps per minibatch, whole sequences
sequence_length: 32      # LSTM unroll; each sequence starts from its stored state
normalize_advantage: true
lr: 3.0e-4
lr_schedule: linear      # constant, linear or cosine, lr -> lr_final over collector.total_frames
lr_final: 3.0e-5
adam_eps: 1.0e-5
max_grad_norm: 0.5
shared_trunk: true       # the critic reads the actor's LSTM features (one trunk pass per minibatch)
