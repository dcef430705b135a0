# Curriculum stage 2, continued by DAgger plus self-improvement (session 10): on each map the
# greedy student's episode is relabelled by the teacher (pursuit), as in stage 2g; the teacher and
# the student sampled twice (T 0.5) play the same starts, and a sampled episode that beats both
# the teacher and the greedy student adds its own moves. Stage 2k (`select_rule: best`, cloning
# the best episode outright) lost validation S 1.0 -> 0.67 in 93 maps: the teacher's winning
# episodes carry no DAgger relabelling of the student's states.
stage: 2
network: small
init_from: models/train/stage2g/checkpoint.pt
out: models/train/stage2l
seed: 6
workers: 2                # two Ray rollout actors; the learner's updates are small beside them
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
  episodes: 200
  lr: 0.0002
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
  every_minutes: 15
