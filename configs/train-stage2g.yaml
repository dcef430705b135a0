# Curriculum stage 2 for the 11-input model (session 8): difficult maps (corridor, hybrid, complex),
# 4-6 robots, 384 steps, from stage 1's weights (configs/train-stage1-long.yaml). DAgger only: in
# sessions 6-7 discrete SAC at lr 1e-5 for 54 episodes moved the policy without improving on its
# warm start (models/HISTORY.md, "What limits the warm start"), so this budget goes to imitation on the harder maps.
stage: 2
network: small
init_from: models/train/stage1g-long/checkpoint.pt
out: models/train/stage2g
seed: 2
workers: 0                # rollouts in the driver: the other core runs evaluation meanwhile
checkpoint_minutes: 3
maps:
  kinds: [corridor, hybrid, hybrid, complex]   # hybrid twice: the preset most evaluated
  robots: [4, 6]
  max_steps: 384
bc:
  teacher: pursuit
  episodes: 40
  beta_start: 0.3
  beta_end: 0.0
  lr: 0.0002
  batch: 64
  updates_per_episode: 20
sac:
  episodes: 0
  init_log_alpha: -6.0    # authors' stage-2 figure (used when sac.episodes > 0)
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 10
