# Curriculum stage 2, continued by expert iteration (session 10): on each map the teacher
# (pursuit), the student greedy and the student sampled twice play the same starts; the best
# episode (success first, then the least D) is cloned. Where the student beat its teacher, it
# learns from its own better episode, so the policy can pass the teacher that DAgger caps it at.
# Episodes as the paper presets evaluate them (4 robots, 196 steps, corridor at split_radius 70).
# Result (session 10): stopped after 93 maps (34 min): validation S 1.0 / D 1353 -> 0.83 / 1838
# (41 maps) -> 0.67 / 1688 (89 maps); the teacher won 53 % of maps and its episodes, cloned with
# no relabelling of the student's own states, pull the student off its DAgger footing. Successor:
# configs/train-stage2l.yaml (select_rule: improve).
stage: 2
network: small
init_from: models/train/stage2g/checkpoint.pt
out: models/train/stage2k
seed: 5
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
  episodes: 200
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
  every_minutes: 15
