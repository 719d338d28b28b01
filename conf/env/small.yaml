# A small arena for tests and smoke runs: same rules, 200 x 160 m, 30-second bouts.
defaults:
  - default
  - _self_

map_size: [200.0, 160.0]
max_steps: 300
