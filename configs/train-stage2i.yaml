# Curriculum stage 2, continued again (session 9): 60 DAgger episodes from stage 2h
# (configs/train-stage2h.yaml) with two train/eval mismatches removed: corridor episodes move as
# configs/paper-corridor.yaml evaluates them (split_radius 70: long legs through known maze), and
# the students cannot idle on their node while utility is left (planners.ir2.stay_with_utility
# false, as the shipped model is evaluated), so DAgger labels the states that follow instead.
stage: 2
network: small
init_from: models/train/stage2h/checkpoint.pt
out: models/train/stage2i
seed: 4
workers: 0                # rollouts in the driver: the other core runs evaluation meanwhile
checkpoint_minutes: 3
maps:
  kinds: [corridor, corridor, hybrid, complex]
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
