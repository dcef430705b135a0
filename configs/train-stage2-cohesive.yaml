# DAgger from stage 2w toward pursuit with its cohesion term (session 23): a teacher that keeps the
# team loosely together (viewpoints farther than 120 cells from every teammate known where it is
# score exp(-(d - 120) / 120); configs/diag-hybrid-cohesive.yaml). Pursuit with it was 2.8 %
# shorter than without on 100 hybrid maps of eval seed 0 (1140 against 1173, map by map -33 +- 25).
# The student reads the factor as its 14th input (`near_team`, with `allocated` the 13th); only
# those two new columns train, so 2w's behaviour is kept where they do not matter.
stage: 2
network: small-14
init_from: models/train/stage2w/model.pt
out: models/train/stage2-cohesive
seed: 44
workers: 0
checkpoint_minutes: 4
maps:
  kinds: [hybrid, corridor]
  robots: [4, 4]
  max_steps: 196
env:
  planners:
    ir2: {stay_with_utility: false}
    pursuit: {cohesion_radius: 120.0, cohesion_length: 120.0}
env_by_kind:
  corridor:
    planner: {split_radius: 70.0}
bc:
  teacher: pursuit
  episodes: 600
  beta_start: 0.0
  beta_end: 0.0
  lr: 0.001
  train_inputs_from: 12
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
