# Curriculum stage 2: difficult maps (corridor, hybrid, complex), 4-6 robots, 384 steps, starting
# from stage 1's weights. DAgger continues (beta low), then discrete SAC with a critic warm-up and
# a BC term so the young critics do not undo the warm start.
stage: 2
network: small-8            # 8 inputs, as trained in sessions 5-7 (resumable)
init_from: models/train/stage1/checkpoint.pt
out: models/train/stage2
seed: 2
workers: 1
checkpoint_minutes: 3
maps:
  kinds: [corridor, hybrid, hybrid, complex]   # hybrid twice: the preset most evaluated
  robots: [4, 6]
  max_steps: 384
bc:
  teacher: pursuit
  episodes: 60
  beta_start: 0.5
  beta_end: 0.0
  lr: 0.0002
  batch: 64
  updates_per_episode: 16
sac:
  episodes: 100   # 40 planned; raised to 100 when resumed in session 7 (SAC had had 15 episodes)
  init_log_alpha: -6.0    # authors' stage-2 figure
  critic_warmup: 200      # gradient steps on the critics alone before the policy moves
  bc_weight: 0.5
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 10
