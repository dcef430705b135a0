# As configs/train-stage2-alloc.yaml (the `allocated` input's column alone, from 2w), with the
# input left 0 for a robot in contact with nobody (`ObservationParams.alloc_alone` False, the
# default since this run): stage 2-alloc, trained with it on for lone robots too, matched pursuit
# with every map shared (828 against 827 cells, 50 hybrid maps) but under the paper's comms
# finished the union of the maps later than 2w (step 79 against 74, 30 maps). Session 22.
stage: 2
network: small-13
init_from: models/train/stage2w/model.pt
out: models/train/stage2-alloc-c
seed: 43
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
