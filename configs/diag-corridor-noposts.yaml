# The paper preset configs/paper-corridor.yaml with the ir2 planner's search posts off: the
# handover as shipped until session 30 (finished robots walk a stale teammate's predicted way).
# It reproduces the `2w-*` files of models/eval/:
# `ir2swarm eval --config configs/diag-corridor-noposts.yaml --planner ir2`.
sim:
  n_robots: 4
  max_steps: 196
  sensor_range: 80
  done_fraction: 0.99
comms:
  model: signal
eval:
  kind: corridor
  episodes: 100
  seed: 0
planner:
  split_radius: 70.0  # split moves only near frontier: maze commutes would spend the step budget
planners:
  preplanned:
    # success on 16 generated corridor maps (eval seed 1000): T=70 44 %, 110 69 %, 150 75 %
    # (round trips through the maze outgrow the 196-step budget); T=150 with replan_on_contact
    # (a complete meeting before the deadline starts the next agreement) 100 %. On 30 maps of seed
    # 1000 (session 19): T=100 63 %, 120 80 %, 150 96.7 %, 180 86.7 %; again after session 27's
    # replan_on_contact fix: 70 %, 90 %, 96.7 %, 73.3 %. Eval seeds 0 / 2 / 3 (100 maps each) at
    # T=150 finished 94 / 84 / 85 %; with session 28's take-back of proposals nobody heard,
    # 94 / 92 / 90 %, and seeds 4 / 5 84 / 87 % (89.4 % over 500 maps): below the 95 % a fair
    # baseline needs; see README
    budget: 150
    replan_on_contact: true
  ir2:
    handover_post_age: 0
