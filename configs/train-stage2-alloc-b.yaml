# As configs/train-stage2-alloc.yaml, but the whole network trains (lr 3e-5), so it can learn to
# lean on the `allocated` input beyond one first-layer column (session 22).
stage: 2
network: small-13
init_from: models/train/stage2w/model.pt
out: models/train/stage2-alloc-b
seed: 42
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
  lr: 0.00003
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
