# The paper's test protocol on complex maps (Table "Training performance and ablation test"):
# 5 robots, 384 steps, signal-strength comms, success = every robot's own map >= 99% explored.
# Maps: generated complex maps (override with --maps DIR for a folder of PNGs).
sim:
  n_robots: 5
  max_steps: 384
  sensor_range: 80
  done_fraction: 0.99
comms:
  model: signal
eval:
  kind: complex
  episodes: 100
  seed: 0
