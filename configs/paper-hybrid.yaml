# The paper's test protocol on hybrid maps (Table "Training performance and ablation test"):
# 4 robots, 196 steps, signal-strength comms, success = every robot's own map >= 99% explored.
# Maps: generated hybrid maps (override with --maps DIR for a folder of PNGs).
sim:
  n_robots: 4
  max_steps: 196
  sensor_range: 80
  done_fraction: 0.99
comms:
  model: signal
eval:
  kind: hybrid
  episodes: 100
  seed: 0
planners:
  preplanned:
    budget: 70  # T; 100 % of 16 generated hybrid maps (eval seed 1000); see README
