# Curriculum stage 2: discrete SAC from stage 2w again (session 22), with stage 2z's critics.
# 2z (session 20) drifted from its warm start (validation D 1223 -> 1264 in 416 policy steps, at 16
# updates per episode) without getting better in 82 episodes. Here: the policy starts from 2w
# (anchored to it by a four times larger KL weight), the critics from 2z's final checkpoint
# (800 Monte-Carlo warm-up steps and 464 TD steps on 2w-like policies), refitted on returns for
# 200 steps while the empty replay refills, and 4 updates per episode instead of 16, so one CPU
# core gets about three times the episodes per update: more data behind every policy step.
stage: 2
network: small-12
init_from: models/train/stage2w/model.pt
init_critics_from: models/train/stage2z/checkpoint.pt
out: models/train/stage2z2
seed: 32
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
  teacher: ""
  episodes: 0
sac:
  episodes: 2000
  lr: 0.00001
  critic_lr: 0.0003
  batch: 64
  updates_per_episode: 4
  learning_starts: 2000
  replay: 10000
  init_log_alpha: -6.0
  critic_warmup: 200
  warmup_target: mc
  kl_weight: 20.0
  bc_weight: 0.0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 15
  snapshots: true
