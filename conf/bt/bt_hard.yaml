# bt_hard: quick and precise; crouches and aims down sights, fires short controlled
# bursts, peeks from cover edges, looks all round on patrol, falls back to cover when hurt and reloads there.
# Every knob is documented in league/bt/levels.py (BTLevel) and docs/behavior_trees.md.
branches: [take_cover, reload, engage, chase, search, patrol]
reaction_s: 0.15
reaction_jitter: 0.3
aim_error_deg: 0.25
aim_priority: [torso, head, legs]
max_turn_deg: 45.0
recoil_control: 1.0
burst_rounds: 4
burst_pause_s: 0.2
fire_tolerance: 1.5
fire_range_m: 300.0
ads: true
fight_posture: crouch
peek: true
engage_range_m: 50.0
cover_health: 0.5
cover_hold_s: 3.0
reload_below: 0.25   # the arena allows a reload from a quarter of the magazine down
chase_s: 12.0
search_s: 30.0
search_radius_m: 20.0
move_speed: sprint
scan_deg: 45.0
look_around_s: 3.0
