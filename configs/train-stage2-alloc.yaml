# Curriculum stage 2 (session 22): DAgger from pursuit for the `allocated` input (the graph path to
# the viewpoint pursuit's greedy allocation gives this robot, computed from its own observation).
# Why: with every map shared at once the policy travelled 6 % more than pursuit (877 against 827
# cells, 50 hybrid maps of eval seed 1), while its endgame under the paper's comms is shorter than
# pursuit's: the split of the frontier among robots in contact is what it imitates worst. The
# input's next hop matches pursuit's label on 64 % of the decisions where it marks one (2w's own
# choice: 44 %). As stage 2w did for claim_lower, only the new input's first-layer column trains
# (`train_inputs_from: 12`), from 2w, so nothing 2w learnt moves.
stage: 2
network: small-13
init_from: models/train/stage2w/model.pt
out: models/train/stage2-alloc
seed: 41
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
  every_minutes: 8
  snapshots: true
