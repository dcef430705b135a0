# Curriculum stage 2, DAgger from the shipped soup (models/ir2.pt: stage 2n ep. 181 + stage 2q
# ep. 40) with the privileged teacher `pursuit-oracle`: pursuit that knows what the whole team has
# explored (ir2swarm/planners/oracle.py). Imitating pursuit made the policy level with pursuit; a
# teacher that knows more is the next step (it travels 0.95x pursuit on 30 hybrid maps of eval
# seed 2). The student drives (beta 0) under every evaluation rule, one Ray actor, a snapshot
# every 8 minutes to average with the soup's members.
stage: 2
network: small
init_from: models/train/soup13/model.pt  # the session-13 soup: models/ir2.pt in sessions 13-18
out: models/train/stage2t
seed: 17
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
  teacher: pursuit-oracle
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
