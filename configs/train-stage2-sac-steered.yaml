# Curriculum stage 2, SAC steered by critics that can steer (session 24, for a later session).
# The policy from 2w; the critics from `configs/train-stage2-critics.yaml`, trained under the fixed
# 2w policy. Followed greedily those failed 0 of 6 probe maps after 840 updates, 2 of 6 after 1032
# and 4 of 12 after 1480: not reliable yet. Probe them first (`python scripts/critic_probe.py
# models/train/stage2-critics/checkpoint.pt 12`) and start this run only once greedy on them
# finishes the probe maps at about the policy's D.
# Against stage2-sac-long (its critics could not rank the slots when its policy began to move:
# greedy on them failed 3 of 6 probe maps, and its policy drifted to +34 +- 36 cells against 2w on
# 100 maps of eval seed 0): 200 more critic steps on the new replay before the policy moves, then
# one policy step per 4 critic steps (`policy_every`), so the critics keep up with the policy they
# steer. Re-probe the critics at every checkpoint; judge snapshots on 100 maps of eval seed 0
# against models/eval/2w-hybrid-s0.json.
stage: 2
network: small-12
init_from: models/train/stage2w/model.pt
init_critics_from: models/train/stage2-critics/checkpoint.pt
out: models/train/stage2-sac-steered
seed: 35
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
  warmup_target: td
  policy_every: 4
  kl_weight: 2.0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 30
  snapshots: true
