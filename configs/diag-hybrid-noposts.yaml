# The paper preset configs/paper-hybrid.yaml with the ir2 planner's search posts off: the
# handover as shipped until session 30 (finished robots walk a stale teammate's predicted way).
# It reproduces the `2w-*` files of models/eval/:
# `ir2swarm eval --config configs/diag-hybrid-noposts.yaml --planner ir2`.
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
  ir2:
    handover_post_age: 0
