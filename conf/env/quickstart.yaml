# The small arena with 60-second bouts: time to search for a silent opponent (+experiment=quickstart).
defaults:
  - small
  - _self_

max_steps: 600
