# Curriculum stage 2, DAgger from the session-13 soup (models/ir2.pt at 2b5fc58: the weight average
# of stage 2n ep. 181 and stage 2q ep. 40). Soups of a model and an early snapshot fine-tuned from
# it beat both members on eval seed 1; this run makes the next members: a snapshot every 8 minutes,
# to be averaged with the soup's members and chosen on eval seed 1. Otherwise as 2q: the student
# drives (beta 0) under every evaluation rule, pursuit labels, one Ray actor.
stage: 2
network: small
init_from: models/train/soup13/model.pt  # the session-13 soup: models/ir2.pt in sessions 13-18
out: models/train/stage2s
seed: 16
workers: 1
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
