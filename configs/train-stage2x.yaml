# Curriculum stage 2: as stage 2w, but the first layer's columns of all four coordination inputs
# train (goal_lower, goal_higher, own_goal and the new claim_lower: `bc.train_inputs_from: 8`),
# so the network can re-weigh the flat disc against the graded claim; everything else frozen.
stage: 2
network: small-12
init_from: models/train/soup13/model.pt  # the session-13 soup: models/ir2.pt in sessions 13-18
out: models/train/stage2x
seed: 25
workers: 0
checkpoint_minutes: 3
maps:
  kinds: [hybrid, corridor]
  robots: [4, 4]
  max_steps: 196
env:
  planners:
    ir2: {stay_with_utility: false}
env_by_kind:
  corridor:
    planner: {split_radius: 70.0}
bc:
  teacher: pursuit
  episodes: 600
  beta_start: 0.0
  beta_end: 0.0
  lr: 0.001
  train_inputs_from: 8
  batch: 64
  updates_per_episode: 20
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 8
  snapshots: true
