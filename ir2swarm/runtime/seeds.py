"""How a runtime run's --seed maps onto the evaluation's seeds.

`ir2swarm eval --seed X` seeds its episode i with `episode_seed(X, i)` (map generation, simulator
reset, planner rngs). A launch is one episode: `--seed X` runs eval's episode 0, so `launch --seed X
--map F` reproduces `eval --seed X --maps DIR_WITH_ONLY_F --episodes 1`.
"""

from __future__ import annotations


def episode_seed_for_run(seed: int) -> int:
    from ir2swarm.eval.harness import episode_seed

    return episode_seed(int(seed), 0)
