# Candidate rule (session 29, models/HISTORY.md): the paper preset configs/paper-hybrid.yaml with
# the ir2 planner's search posts on (finished robots wait at their own region's centre for a
# teammate whose news is over 60 steps old). Not the default until pursuit is measured with the
# same rule (ambush_post_age). `ir2swarm eval --config configs/diag-hybrid-posts.yaml --planner ir2`.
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
    handover_post_age: 60
