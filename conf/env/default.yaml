# The arena of the paper: 1000 x 400 m, eight spawn regions, 10 Hz decisions.
# Keys are envs.config.ArenaConfig (a typed schema: a wrong key or type stops the run).
map_size: [1000.0, 400.0]
map_seed: 0
map_file: null            # a saved map (docs/map_format.md) instead of a generated one
obstacle_density: 1.0
terrain: generated        # generated | settled (settlements, compounds, roads, ridges, a ravine) | flat
settlements: 1.0          # terrain settled only: how much of each, 0 (none) to 4
woods: 1.0
relief: 1.0
max_steps: 3000           # 5 minutes at 10 Hz; 24000 is a 40-minute match
decision_hz: 10.0
physics_substeps: 4
region: null              # null draws a spawn region per match
spawn_distance: [30.0, 150.0]
spawn_area: region       # "map" spawns anywhere on the map (coverage runs)
view_fov_deg: 90.0
depth_vfov_deg: 45.0
view_range: 300.0
depth_range: 100.0
lidar_range: 40.0
intel_ping_s: 0.0         # every this many seconds each side learns where the other is (0: never)
render_mode: null
rewards:
  win: 20.0
  lose: -20.0
  draw: -25.0
  navigation: 0.05
  hit_dealt: 1.0
  hit_taken: -1.0
  damage_dealt: 0.05        # per point of health
  damage_taken: -0.05
  aim: 0.02                 # per degree the barrel turned toward a visible target
  blind_fire: -0.05
  jitter: -0.02
  posture_spam: -0.05
  exposed_under_fire: -0.05
  navigation_own_motion: true  # navigation pays own motion toward the opponent; false: change of distance (paper)
nsrl:
  navmesh: true               # path_type may choose navmesh paths; false masks them (pure RL)
  shooting_rules: true        # in combat shots land in the confidence region; false: raw aim (pure RL)
  navmesh_slice_steps: 10     # navmesh requests honoured every 10 decisions (1 s)
  navmesh_time_limit_s: 30.0
  navmesh_true_target: false  # path to the true position instead of the last known one
  navmesh_search: true        # with nothing known, navmesh_target walks to the least visited part of the region
  search_cell_m: 10.0
  confidence_angle_deg: 1.527525442212927  # arctan(40/1500), the paper's baseline angle
  confidence_follows_spread: true  # the baseline scaled by the rifle's spread over standing still's
  burst_gap_s: 0.25
  engage_angle_deg: 15.0      # the rule takes a shot only when the barrel points this close to the target
