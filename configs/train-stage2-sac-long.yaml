# Curriculum stage 2, SAC at length (session 23 on): discrete SAC from stage 2w, meant to run in
# the background of every session (`--resume`) until it has the paper's thousands of episodes.
# Session 23 found the imitation route at its ceiling: 2w and the allocation models land on
# pursuit's D (hybrid, 300 maps), and even a privileged pursuit that knows what every absent
# teammate has explored is only 2 % shorter (-25 +- 23 cells, 200 maps). What is left is what SAC
# optimises and imitation cannot: the team reward of going back to share.
# Against 2z / 2z2 (sessions 20, 22; 80-85 episodes each, judged on a 6-map validation that cannot
# tell them apart): the authors' 8 gradient steps per episode at batch 128, a KL weight of 2 (20
# held the policy where it was: a 0.04 % weight change in 120 policy steps), critics from 2z's
# checkpoint (Monte-Carlo warm-up on 2w-like returns) refitted for 200 steps on the new replay.
# Judge snapshots on 100 held-out maps (eval seed 1) against models/eval/2w-hybrid-s1.json.
stage: 2
network: small-12
init_from: models/train/stage2w/model.pt
init_critics_from: models/train/stage2z/checkpoint.pt
out: models/train/stage2-sac-long
seed: 33
workers: 0
checkpoint_minutes: 5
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
  episodes: 8000
  lr: 0.00001
  critic_lr: 0.0003
  batch: 128
  updates_per_episode: 8
  learning_starts: 2000
  replay: 10000
  init_log_alpha: -6.0
  critic_warmup: 200
  warmup_target: mc
  kl_weight: 2.0
  bc_weight: 0.0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 30
  snapshots: true
