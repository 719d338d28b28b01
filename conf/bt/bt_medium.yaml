# bt_medium: aims down sights, controls part of the recoil, takes cover when hurt.
# Every knob is documented in league/bt/levels.py (BTLevel) and docs/behavior_trees.md.
branches: [take_cover, reload, engage, chase, search, patrol]
reaction_s: 0.4
reaction_jitter: 0.3
aim_error_deg: 0.6
aim_priority: [torso, head, legs]
max_turn_deg: 45.0
recoil_control: 0.5
burst_rounds: 6
burst_pause_s: 0.2
fire_tolerance: 2.5
fire_range_m: 60.0
ads: true
fight_posture: stand
peek: false
engage_range_m: 40.0
cover_health: 0.4
cover_hold_s: 3.0
reload_below: 0.25
chase_s: 10.0
search_s: 25.0
search_radius_m: 15.0
move_speed: run
scan_deg: 40.0
look_around_s: 0.0
