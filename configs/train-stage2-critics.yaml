# Curriculum stage 2, the critics alone (session 24): can more policy evaluation give critics that
# rank the slots well enough to steer? The stage2-sac-long critics (MC warm-up in 2z, then 1448
# TD updates), followed greedily (argmax of min(Q1, Q2)), failed 3 of 6 hybrid episodes that the
# policy finishes (`scripts/critic_probe.py`), and their argmax was the policy's on 8 % of the
# decisions: a policy step toward them moves the policy the wrong way. Here the policy stays 2w
# (sampled, as SAC rolls out) and only the critics train (TD targets, the authors' batch and 8
# updates per episode); judge them with `python scripts/critic_probe.py models/train/stage2-critics/checkpoint.pt 12`.
# Session 24 (one core): greedy on its critics failed 0 of 6 probe maps at 840 updates (D 1363 against
# the policy's 1188), 2 of 6 at 1032, 4 of 12 at 1480 (the end of the session-24 run, 75 min): not reliable.
stage: 2
network: small-12
init_from: models/train/stage2w/model.pt
init_critics_from: models/train/stage2-sac-long/checkpoint.pt
out: models/train/stage2-critics
seed: 34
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
  critic_warmup: 100000000  # the policy never moves
  warmup_target: td
validation:
  episodes: 0
