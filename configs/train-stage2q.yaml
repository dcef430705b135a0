# Curriculum stage 2, DAgger from the shipped model (stage 2n at episode 181, session 11) under
# every rule it now runs under in evaluation: backtrack "once" and the end-of-mission handover
# (session 12; the rule's own decisions are not cloned). Otherwise as 2n: the student drives every
# step (beta 0), the pursuit teacher labels, eval-like episodes (4 robots, 196 steps, hybrid and
# corridor). One Ray actor (the other core ran evaluations); a snapshot at every validation, to be
# chosen on eval seed 1.
stage: 2
network: small
init_from: models/train/stage2n/model-ep181.pt
out: models/train/stage2q
seed: 14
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
  every_minutes: 12
  snapshots: true
