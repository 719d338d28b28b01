# The policy network's sizes (schema: models.config.ModelConfig; every key documented there).
# Sized for CPU self-play: about 0.7 M parameters; see benchmarks/policy.py for its speed.
scalar_width: 128      # output width of each feed-forward encoder: basic, opponent, env
depth_channels: [8, 16]  # depth 2-D convs: a 4x4 stride-4 patch conv, then 3x3 stride 2
depth_width: 128       # depth encoder output width
lidar_channels: [16, 16] # lidar 1-D circular convs, kernel 5, stride 2 each
lidar_width: 64        # lidar encoder output width
fusion_width: 256      # fusion layer over the concatenated encoders: the LSTM's input
lstm_size: 128         # LSTM hidden size (the recurrent state carried in the tensordict)
head_width: 128        # policy torso width = width of each value embedding of the heads
head_hidden: 64        # hidden width of each of the nine action heads
value_hidden: 128      # hidden width of the value head
action_rules: true     # AND the rule table (models/rules.py) with the env masks; false: env masks alone
