# Curriculum stage 2, DAgger continued from stage 2q's final model (session 13). 2q's final model
# was better than the shipped one on eval seed 1 hybrid (100 % / 1270 vs 1332) and worse on
# corridor (93.3 % / 3440 vs 3296), so corridor maps get two thirds of the episodes here.
# Otherwise as 2q: the student drives (beta 0) under every evaluation rule, pursuit labels,
# one Ray actor, a snapshot at every validation, chosen on eval seed 1.
stage: 2
network: small
init_from: models/train/stage2q/model.pt
out: models/train/stage2r
seed: 15
workers: 1
checkpoint_minutes: 3
maps:
  kinds: [hybrid, corridor, corridor]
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
  lr: 0.0001
  batch: 64
  updates_per_episode: 20
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 10
  snapshots: true
