# Curriculum stage 2, session 31: DAgger from the shipped model (2w) weighted toward the decisions
# that start a long split. Why: the decisions in the 10 steps before a robot loses its last link for
# 100+ steps agree with pursuit 0.40 of the time against 0.56 elsewhere (session 30,
# scripts/split_agreement.py), and pursuit driving just those steps shortens most such hybrid
# episodes (scripts/split_override.py). Each such decision enters the dataset `split_weight` times
# with pursuit's label; every other decision is labelled with the student's own greedy slot, so
# that only the split states pull the whole network (whole-network DAgger toward pursuit's labels
# everywhere drifted, stage 2v). Outcome (session 31): it drifted too (episode 117 on hybrid seed 6:
# +106 ± 43 cells against 2w), and random moves on those steps shorten the episodes as much as
# pursuit's do, so the premise does not hold; not kept.
stage: 2
network: small-12
init_from: models/ir2.pt  # stage 2w
out: models/train/stage2-splits
seed: 31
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
  episodes: 400
  beta_start: 0.0
  beta_end: 0.0
  lr: 0.0001
  batch: 64
  updates_per_episode: 20
  dataset: 20000
  split_long: 80
  split_window: 10
  split_weight: 30
  label_elsewhere: student
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 10
  snapshots: true
