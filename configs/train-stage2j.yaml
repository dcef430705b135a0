# Curriculum stage 2, continued (session 9): 60 DAgger episodes from stage 2i with stage 2g's map
# mix (hybrid half the episodes): stage 2h's corridor-heavy mix took corridor S from 60 to 83 % on
# the first 30 maps, hybrid S from 97 to 87 %. Same settings as stage 2i otherwise.
stage: 2
network: small
init_from: models/train/stage2i/checkpoint.pt
out: models/train/stage2j
seed: 5
workers: 0                # rollouts in the driver: the other core runs evaluation meanwhile
checkpoint_minutes: 3
maps:
  kinds: [corridor, hybrid, hybrid, complex]   # hybrid back to half: 2h (corridor-heavy) lost hybrid S on 30 maps
  robots: [4, 6]
  max_steps: 384
env:
  planners:
    ir2: {stay_with_utility: false}
env_by_kind:
  corridor:
    planner: {split_radius: 70.0}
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
