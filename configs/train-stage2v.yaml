# Curriculum stage 2, DAgger from the shipped soup (models/ir2.pt) with one more input:
# `claim_lower`, the graded distance to a lower-id teammate's heading (session 18). Its column
# of the input layer starts at zero (`init_from` widens 11 -> 12 inputs), so training starts
# from the soup's exact scores. Why: on linked robots right behind a teammate, `goal_lower`
# reads 1 on every slot and agreement with the teacher falls to 0.28-0.37 (session 17). The
# student drives (beta 0) under every evaluation rule (the `spread` rule included).
stage: 2
network: small-12
init_from: models/train/soup13/model.pt  # the session-13 soup: models/ir2.pt in sessions 13-18
out: models/train/stage2v
seed: 21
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
  every_minutes: 8
  snapshots: true
