# Curriculum stage 2, continued (session 9): 60 more DAgger episodes from the shipped stage-2
# model (configs/train-stage2g.yaml), corridor mazes drawn twice as often as before: the student's
# states there are where it still fails (runs out of steps with the team spread).
stage: 2
network: small
init_from: models/train/stage2g/checkpoint.pt
out: models/train/stage2h
seed: 3
workers: 0                # rollouts in the driver: the other core runs evaluation meanwhile
checkpoint_minutes: 3
maps:
  kinds: [corridor, corridor, hybrid, complex]   # corridor twice: the widest gap to pursuit (S 60 % vs 97 %)
  robots: [4, 6]
  max_steps: 384
bc:
  teacher: pursuit
  episodes: 60
  beta_start: 0.2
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
