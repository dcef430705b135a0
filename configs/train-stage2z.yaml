# Curriculum stage 2: discrete SAC from stage 2w (models/ir2.pt), as stage 2y but with the two
# stabilisers 2y lacked (session 20). 2y's critics, 300 TD warm-up steps from scratch, still swung
# (q loss 0.6-145) when the policy started to move, and validation D went 1223 -> 1402 in 436
# policy steps. Here the critics first regress onto Monte-Carlo returns of the warm start's own
# sampled episodes (warmup_target: mc) for 800 steps, and the policy is then held near its warm
# start by a KL term (kl_weight) instead of being pulled toward pursuit (bc_weight 0).
# kl_weight 5 is a first guess against Q gaps of a few units between slots (returns ~100 an
# episode); nothing here was tuned.
stage: 2
network: small-12
init_from: models/train/stage2w/model.pt
out: models/train/stage2z
seed: 31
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
  teacher: ""   # no labels needed: no DAgger episodes, no BC term
  episodes: 0
sac:
  episodes: 1000
  lr: 0.00001             # the authors' figure, for the policy
  critic_lr: 0.0003
  batch: 64
  updates_per_episode: 16
  learning_starts: 2000
  replay: 10000
  init_log_alpha: -6.0    # authors' stage-2 figure
  critic_warmup: 800
  warmup_target: mc
  kl_weight: 5.0
  bc_weight: 0.0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 10
  snapshots: true
