# Curriculum stage 2, session 31: DAgger on complex maps only, from the shipped model (2w), with
# only the input layer training (`bc.train_inputs_from: 0`: all 12 columns of the node embedding,
# the attention layers and the pointer frozen). Why: 2w was fitted on hybrid and corridor maps and
# is behind pursuit on complex ones (+501 ± 251 cells over 60 maps of eval seeds 3 and 6); the
# whole-network DAgger runs (2v, 2-splits) drifted, the input-layer-only one (2w) did not.
# Complex episodes as the paper preset plays them: 5 robots, 384 steps, every move split (the
# default split_radius 0). Outcome (session 31): episode 35 looked even with pursuit on complex
# seeds 3 and 6 and lost on seed 0 (+509 ± 211 against 2w) and on hybrid seed 0; not kept.
stage: 2
network: small-12
init_from: models/ir2.pt  # stage 2w
out: models/train/stage2-complex
seed: 32
workers: 0
checkpoint_minutes: 3
maps:
  kinds: [complex]
  robots: [5, 5]
  max_steps: 384
env:
  planners:
    ir2: {stay_with_utility: false}
bc:
  teacher: pursuit
  episodes: 200
  beta_start: 0.0
  beta_end: 0.0
  lr: 0.0003
  train_inputs_from: 0
  batch: 64
  updates_per_episode: 20
sac:
  episodes: 0
validation:
  kind: complex
  episodes: 3
  robots: 5
  max_steps: 384
  every_minutes: 15
  snapshots: true
