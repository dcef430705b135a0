# Curriculum stage 2, expert iteration from the shipped model (stage 2n at episode 181, session 11),
# now that students move as in evaluation (session 10's fix) and bridge as the baselines do
# (session 11's). On each map the teacher (pursuit), the greedy student and the student sampled
# twice at T 0.5 play the same starts; DAgger relabels the greedy episode, and a sampled episode
# that beat both the teacher and the greedy student adds its own moves (`select_rule: improve`,
# as 2l, which ran before both fixes). A snapshot is kept at every validation, to be chosen on
# held-out maps (eval seed 1), never on the maps it is reported on (eval seed 0).
stage: 2
network: small
init_from: models/train/stage2n/model-ep181.pt
out: models/train/stage2p
seed: 13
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
  teacher: pursuit
  select: [teacher, greedy, "sample:0.5", "sample:0.5"]
  select_rule: improve
  episodes: 400
  lr: 0.0001
  batch: 64
  updates_per_episode: 20
  dataset: 60000
sac:
  episodes: 0
validation:
  kind: hybrid
  episodes: 6
  robots: 4
  max_steps: 196
  every_minutes: 12
  snapshots: true
