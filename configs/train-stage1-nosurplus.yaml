# Ablation of curriculum stage 1: as configs/train-stage1.yaml with the map-surplus feature zeroed.
# CPU budget (2 cores, sessions of 3 h): a DAgger warm start from the strongest baseline does the
# heavy lifting, discrete SAC fine-tunes; the authors' SAC figures are the defaults in
# ir2swarm/train/config.py and only what is changed here differs.
stage: 1
map_surplus: false       # the ablation: map-surplus feature zeroed, no surplus reward (same budget as stage 1)
network: small-8          # 8 inputs, as trained in session 7 (resumable)
out: models/train/stage1-nosurplus
seed: 1
workers: 1                # one Ray rollout actor; the learner runs in the driver (2 cores)
checkpoint_minutes: 3
maps:
  kinds: [simple, corridor]
  robots: [3, 5]
  max_steps: 196
bc:
  teacher: pursuit        # the strongest baseline on every preset
  episodes: 40
  beta_start: 1.0
  beta_end: 0.2
  lr: 0.0003
  batch: 64
  updates_per_episode: 16
sac:
  episodes: 0             # stage 1 on CPU: imitation only; SAC fine-tunes in stage 2
  init_log_alpha: -2.0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 8
env:
  planner: {split_radius: 0.0}
