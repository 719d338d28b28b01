# A tiny policy for tests and smoke runs: the same architecture, a few thousand
# weights per layer (schema: models.config.ModelConfig).
scalar_width: 16
depth_channels: [4]
depth_width: 16
lidar_channels: [4]
lidar_width: 16
fusion_width: 32
lstm_size: 16
head_width: 16
head_hidden: 16
value_hidden: 16
action_rules: true
