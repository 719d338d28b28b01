# What the run writes besides weights (schema: league.train.config.LoggerConfig).
tensorboard: true         # RUN_DIR/tensorboard
progress_bar: true        # live bar on a terminal; elsewhere a line every console_every updates
console_every: 10
checkpoint_seconds: 600   # RUN_DIR/checkpoints every 10 minutes and at exit
keep_checkpoints: 3
video_every: 50           # an evaluation match as a clip in tensorboard every 50 updates (league runs)
