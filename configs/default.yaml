# The paper preset (IR2, Tan et al.): units are cells (1 cell = 1 m on the paper's maps) and steps.
sim:
  n_robots: 4
  max_steps: 196
  sensor_range: 80
  done_fraction: 0.99
comms:
  model: signal          # log-distance path loss through walls; or: proximity
  range: 80.0            # proximity range (cells), used when model: proximity
  p_t: -20.0             # dBm
  threshold: -70.0       # dBm
  pl0: 31.0              # dB
  d0: 35.0               # cells
  gamma: 2.0
  gamma_obs: 4.0
  loss: 0.0              # message drop probability
  latency_ticks: 0
  bandwidth_bytes_per_tick: null
