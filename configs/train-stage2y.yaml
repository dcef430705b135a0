# Curriculum stage 2: discrete SAC with the paper's reward, from stage 2w (the shipped soup plus
# its fitted `claim_lower` column). Every DAgger stage since session 9 imitated pursuit and ended
# level with it; imitation cannot pass its teacher, the reward can. The critics start from scratch,
# so they train alone first (critic_warmup) at their own, faster rate (critic_lr), and a BC term
# on pursuit's labels keeps the policy near its start while they are young. Same maps, robots
# and rules as 2w.
stage: 2
network: small-12
init_from: models/train/stage2w/model.pt
out: models/train/stage2y
seed: 29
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
  teacher: pursuit   # labels for the BC term only (no DAgger episodes)
  episodes: 0
sac:
  episodes: 1000
  lr: 0.00001             # the authors' figure, for the policy
  critic_lr: 0.0003       # critics from scratch: 300 warm-up steps at 1e-5 fit nothing (session 7)
  batch: 64               # half the authors' 128: twice the updates per CPU minute
  updates_per_episode: 16 # ~400 transitions an episode; replay ratio ~2.5
  learning_starts: 2000
  replay: 10000
  init_log_alpha: -6.0    # authors' stage-2 figure
  critic_warmup: 300
  bc_weight: 0.5
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 10
  snapshots: true
