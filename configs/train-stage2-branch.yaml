# Stage 2, policy improvement by branch rollouts (session 21): from the shipped model (2w), no
# teacher. On each training map the student plays its greedy episode; 12 of its decisions by a
# robot out of contact for 15+ steps (where its deficit against pursuit lies: the episodes with a
# robot alone for 75+ steps, models/HISTORY.md "Session 20") are re-played from a copy of the
# simulator with the next most likely slot, everyone greedy after, and labelled with the slot
# whose episode was shorter by more than 10 cells of D (else the greedy slot); 6 other decisions
# keep the greedy slot (anchors: the rest of the behaviour stays). A branch costs 3-5 s and the
# two greedy passes ~15 s, so a map takes ~60 s of one core (6 draws: ~1 relabel per map, 40 % of
# the time in the greedy passes). Small steps (lr 5e-5, 6 updates of 32 per map): the labels are
# exact for the full simulator state but noisy for what the robot observes.
stage: 2
network: small-12
init_from: models/ir2.pt  # stage 2w (models/train/stage2w/model.pt)
out: models/train/stage2-branch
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
  lr: 0.00005
  batch: 32
  updates_per_episode: 6
  branch_states: 12
  branch_alone: 15
  branch_slots: 1
  branch_margin: 10.0
  branch_anchor: 6
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 20
  snapshots: true
