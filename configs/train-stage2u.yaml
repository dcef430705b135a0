# Curriculum stage 2, DAgger from the shipped soup (models/ir2.pt: stage 2n ep. 181 + stage 2q
# ep. 40) with the pursuit teacher, after the far-frontier fix of session 16
# (ir2swarm.policy.batch.FAR_FRONTIER): until then a robot whose nearest utility was more than
# PATH_CLIP away read the same clipped path_to_frontier on every node, so the teacher's labels in
# those states (long commutes to the last frontier of a maze) were noise to the student. The
# student drives (beta 0) under every evaluation rule, one Ray actor, a snapshot every 8 minutes
# to average with the soup's members.
stage: 2
network: small
init_from: models/train/soup13/model.pt  # the session-13 soup: models/ir2.pt in sessions 13-18
out: models/train/stage2u
seed: 19
workers: 1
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
  teacher: pursuit
  episodes: 600
  beta_start: 0.0
  beta_end: 0.0
  lr: 0.0001
  batch: 64
  updates_per_episode: 20
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 8
  snapshots: true
