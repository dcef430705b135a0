# Diagnostic, not a paper preset: paper-hybrid with every map shared at once (proximity links of
# unbounded range), to measure what the comms cost a planner (models/HISTORY.md, "Session 22").
sim:
  n_robots: 4
  max_steps: 196
  sensor_range: 80
  done_fraction: 0.99
comms:
  model: proximity
  range: 100000
eval:
  kind: hybrid
  episodes: 100
  seed: 0
