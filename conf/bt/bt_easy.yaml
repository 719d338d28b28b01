# bt_easy: a slow, loose shooter that sprays from the hip, fights in the open and holds fire until within 40 m.
# Every knob is documented in league/bt/levels.py (BTLevel) and docs/behavior_trees.md.
branches: [take_cover, reload, engage, chase, search, patrol]
reaction_s: 0.7        # from (re)acquiring the enemy to the first shot
reaction_jitter: 0.3   # reaction time varies uniformly by this fraction either way
aim_error_deg: 1.0     # SD of the aim point's offset, redrawn each burst
aim_priority: [torso, legs, head]
max_turn_deg: 20.0     # largest barrel turn per decision
recoil_control: 0.0    # fraction of the recoil pulled back
burst_rounds: 10
burst_pause_s: 0.1
fire_tolerance: 4.0    # fire while the barrel is within this many target radii of the aim point
fire_range_m: 40.0     # hold fire and close in while the enemy is farther than this
ads: false
fight_posture: stand
peek: false
engage_range_m: 30.0   # walk toward a visible enemy farther than this
cover_health: 0.25     # take cover below this health when hit within cover_hold_s
cover_hold_s: 2.0
reload_below: 0.0      # reload only when empty
chase_s: 8.0
search_s: 20.0
search_radius_m: 12.0
move_speed: run
scan_deg: 40.0
look_around_s: 0.0     # every this long out of combat, look all round; 0: never
