"""Does the student part from its teacher where a long split starts? (session 30)

Usage: python scripts/split_agreement.py PRESET|YAML LONG WINDOW SEED:INDEX...
Runs each episode with the greedy shipped policy driving and the pursuit teacher labelling every
decision (the DAgger setting, `ir2swarm.train.env.SwarmEnv`). A split starts where a robot loses
its last link and stays unlinked for LONG steps or more; its WINDOW decisions before that step are
the split's decisions. Prints the student-teacher agreement there and elsewhere.
`scripts/split_override.py` imports `play` from here."""
import sys

import numpy as np
import torch

from ir2swarm.config import load_config
from ir2swarm.eval.episode import split_windows
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate
from ir2swarm.policy.batch import collate
from ir2swarm.train.env import SwarmEnv
from ir2swarm.train.rollout import policy_decides


def preset_config(preset: str):
    return load_config(preset if preset.endswith(".yaml") else f"configs/paper-{preset}.yaml")


def play(cfg, policy, seed: int, index: int, teacher_at=None, random_at=None):
    """One greedy episode labelled by pursuit; where `teacher_at[t, i]` the teacher drives robot i's
    step t instead, where `random_at[t, i]` a uniformly drawn open slot (the control). Returns per
    step the [n] linked flags, the [n] agreements (1 / 0, -1 where the network made no decision)
    and the episode's metrics."""
    es = episode_seed(seed, index)
    rng = np.random.default_rng([seed, index])
    env = SwarmEnv(cfg, teacher="pursuit", policy=policy)
    preps = env.reset(generate(cfg.eval.kind, es), cfg.sim.n_robots, es)
    n = env.n_robots
    linked, agree = [], []
    while True:
        live = [i for i, p in enumerate(preps) if p is not None]
        slots = [0] * n
        t = len(linked)
        if live:
            with torch.no_grad():
                logits = policy(collate([preps[i].inputs for i in live]))
            for i, row in zip(live, logits):
                row = env.students[i].allowed(row, preps[i])
                slots[i] = int(row.argmax())
                if random_at is not None and t < len(random_at) and random_at[t, i]:
                    slots[i] = int(rng.choice(np.flatnonzero(torch.isfinite(row).numpy())))
        linked.append([bool(v.connected) for v in env.views])
        agree.append([int(slots[i] == env.labels[i]) if preps[i] is not None and policy_decides(preps[i]) else -1
                      for i in range(n)])
        use = [teacher_at is not None and t < len(teacher_at) and bool(teacher_at[t, i]) for i in range(n)]
        res = env.step(slots, use)
        if res.done or res.truncated:
            break
        preps = env.observe()
    return np.array(linked), np.array(agree), env.metrics()


def main() -> None:
    from ir2swarm.policy import load_model

    preset, long_steps, window = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    cfg = preset_config(preset)
    policy, _ = load_model(None)
    torch.set_num_threads(1)
    tot = {"split": [0, 0], "other": [0, 0]}  # [agreeing, decisions]
    for tok in sys.argv[4:]:
        seed, index = map(int, tok.split(":"))
        linked, agree, m = play(cfg, policy, seed, index)
        in_split = split_windows(linked, long_steps, window)
        decided = agree >= 0
        rates = {}
        for key, mask in (("split", in_split & decided), ("other", ~in_split & decided)):
            tot[key][0] += int(agree[mask].sum())
            tot[key][1] += int(mask.sum())
            rates[key] = agree[mask].mean() if mask.any() else float("nan")
        print(f"s{seed} m{index}: steps {m['steps']} D {m['distance_max']:.0f} split decisions "
              f"{int((in_split & decided).sum())} agree there {rates['split']:.2f} elsewhere {rates['other']:.2f}", flush=True)
    for key, (a, d) in tot.items():
        print(f"{key}: {d} decisions, agreement {a / max(d, 1):.3f}")


if __name__ == "__main__":
    main()
