# Stage 2, branch rollouts, second run (session 21): as configs/train-stage2-branch.yaml (run A),
# which made the policy worse fast (its episode-49 snapshot, eval seed 1, first 50 hybrid maps:
# S 92 % / D 1408 against 2w's 100 % / 1165), with smaller and surer steps: only alternatives
# that save more than 30 cells become labels, 12 anchors per map, lr 2e-5 and 4 updates per map,
# and samples that carry the robot's action set (closed slots out of the mask).
stage: 2
network: small-12
init_from: models/ir2.pt  # stage 2w (models/train/stage2w/model.pt)
out: models/train/stage2-branch-b
seed: 29
workers: 2
checkpoint_minutes: 3
maps:
  kinds: [hybrid, corridor]
  robots: [4, 4]
  max_steps: 196
env:
  planners:
    ir2: {stay_with_utility: false}
env_by_kind:
  corridor:
    planner: {split_radius: 70.0}
bc:
  teacher: ""
  episodes: 1000
  lr: 0.00002
  batch: 32
  updates_per_episode: 4
  branch_states: 12
  branch_alone: 15
  branch_slots: 1
  branch_margin: 30.0
  branch_anchor: 12
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 15
  snapshots: true
