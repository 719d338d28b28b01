# The learning ladder of curriculum.yaml up to bt_easy itself (+experiment=nsrl_vs_rl): both arms
# climb it with the same promotions, and are measured against its last stage's level.
defaults:
  - curriculum
  - _self_

curriculum:
  - {opponent: bt_static, spawn_distance: [10.0, 30.0], intel_ping_s: 2.0, penalty_scale: 0.0}
  - {opponent: bt_static, spawn_distance: [10.0, 30.0], intel_ping_s: 0.0, penalty_scale: 0.0}
  - {opponent: bt_static, spawn_distance: [20.0, 60.0], intel_ping_s: 10.0, penalty_scale: 0.0}
  - {opponent: bt_static, spawn_distance: [20.0, 60.0], intel_ping_s: 0.0, penalty_scale: 0.0}
  - {opponent: bt_static, intel_ping_s: 10.0, penalty_scale: 0.0}
  - {opponent: bt_static, penalty_scale: 0.25, floor: true}
  - {opponent: bt_easy, reaction_s: 2.0, aim_error_deg: 4.0, penalty_scale: 0.5}
  - {opponent: bt_easy, reaction_s: 1.2, aim_error_deg: 2.0, penalty_scale: 0.5}
  - {opponent: bt_easy, penalty_scale: 1.0, floor: true}
