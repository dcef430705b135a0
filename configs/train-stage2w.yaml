# Curriculum stage 2: as stage 2v (DAgger from the shipped soup with the graded `claim_lower`
# input), but only that input's column of the first layer trains (`bc.train_inputs_from: 11`);
# the soup's other weights stay as they are. Why: 2v trained the whole network and drifted from
# the soup (validation D 1185 -> 1567 in 75 episodes; soup of its episode 27 with the soup: seed 1
# hybrid 96.7 % / 1244 against 100 % / 1198). 64 weights, so a larger learning rate.
stage: 2
network: small-12
init_from: models/train/soup13/model.pt  # the session-13 soup: models/ir2.pt in sessions 13-18
out: models/train/stage2w
seed: 23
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
  train_inputs_from: 11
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
