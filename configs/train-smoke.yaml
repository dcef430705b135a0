# A minute-long run for tests and CI: tiny network, tiny maps budget, in-process rollouts.
stage: 1
network: tiny
out: runs/train-smoke
workers: 0
checkpoint_minutes: 100
maps: {kinds: [simple], robots: [2, 2], max_steps: 6}
bc: {teacher: nearest, episodes: 2, updates_per_episode: 2, batch: 8}
sac: {episodes: 2, learning_starts: 4, batch: 8, updates_per_episode: 2, target_copy_every: 2, critic_warmup: 1, bc_weight: 0.5}
validation: {episodes: 1, kind: simple, robots: 2, max_steps: 4}
