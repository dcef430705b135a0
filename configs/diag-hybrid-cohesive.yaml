# Diagnostic and teacher preset (session 23): the paper's hybrid protocol (configs/paper-hybrid.yaml)
# with pursuit's cohesion term on: viewpoints farther than 120 cells from every teammate (linked:
# where it is; absent, heard within claim_max_age: where pursuit predicts it) score
# exp(-(d - 120) / 120). Not the MTARE baseline (which runs with it off); a candidate teacher for
# the learnt policy. `ir2swarm eval --config configs/diag-hybrid-cohesive.yaml --planner pursuit`.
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
  pursuit:
    cohesion_radius: 120.0
    cohesion_length: 120.0
