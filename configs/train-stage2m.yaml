# Curriculum stage 2, continued by DAgger under the fixed motion (session 10): until then a student
# in a DAgger env drove whole graph edges (the hop split never applied; see models/HISTORY.md,
# "Session 10"), so every earlier model learnt under motion its evaluation does not use. From the
# shipped weights (stage 2g), eval-like episodes: 4 robots, 196 steps, hybrid and corridor (corridor
# at the corridor preset's split_radius 70), students without idle stays.
stage: 2
network: small
init_from: models/train/stage2g/checkpoint.pt
out: models/train/stage2m
seed: 7
workers: 2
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
  episodes: 150
  beta_start: 0.2
  beta_end: 0.0
  lr: 0.0002
  batch: 64
  updates_per_episode: 20
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 12
