# The no-map-surplus ablation of configs/train-stage1-long.yaml: the feature zeroed and no r_s reward
# (DAgger has no reward term, so only the input differs); everything else, seeds included, the same.
# Curriculum stage 1 (paper, "Curriculum Learning"): easy maps, 3-5 robots, 196 steps.
# CPU budget (2 cores, sessions of 3 h): a DAgger warm start from the strongest baseline does the
# heavy lifting, discrete SAC fine-tunes; the authors' SAC figures are the defaults in
# ir2swarm/train/config.py and only what is changed here differs.
stage: 1
network: small            # dim 64, 3 layers, 4 heads: ~4x cheaper per update than the authors' preset
out: models/train/stage1g-long-nosurplus
map_surplus: false
seed: 1
workers: 0                # session 8: rollouts in the driver, one process per run, so two runs (teachers
                          # pursuit and nearest) share the 2 cores; `--workers 1` for a Ray actor
checkpoint_minutes: 3
maps:
  kinds: [simple, corridor]
  robots: [3, 5]
  max_steps: 196
bc:
  teacher: pursuit        # the strongest baseline on every preset
  episodes: 100
  beta_start: 1.0
  beta_end: 0.0
  lr: 0.0003
  batch: 64
  updates_per_episode: 20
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
