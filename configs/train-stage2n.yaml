# Curriculum stage 2, DAgger continued under the fixed motion (session 11): from stage 2m (112
# DAgger episodes from the shipped weights, students moving as in evaluation), the student now
# drives every step (beta 0) and the teacher only labels, at half 2m's learning rate. Eval-like
# episodes as in 2m: 4 robots, 196 steps, hybrid and corridor (corridor at split_radius 70).
stage: 2
network: small
init_from: models/train/stage2m/checkpoint.pt
out: models/train/stage2n
seed: 11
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
  every_minutes: 15
