"""Is a branch label signal or chance? Several perturbed continuations per slot (session 21).

    python scripts/branch_noise.py FIRST:LAST [M] [TEMPERATURE] [ROWS.json]
    python scripts/branch_noise.py --pool ROWS.json...

As scripts/branch_sensitivity.py (hybrid maps FIRST..LAST-1 of the seed-4242 training stream, the
shipped model), on 4 of the 12 decisions it draws per map, but each decision's greedy slot and next
most likely slot are both played to the end M times (default 4) with every later decision sampled
at TEMPERATURE (default 0.5; Gumbel-max over the allowed logits), the two slots under common random
numbers (continuation m of both draws the same noise). Prints, over the decisions where every
episode succeeds: how many have a mean dD (alternative - greedy) beyond 2 SE, and how well the
deterministic continuation's dD (a branch label's evidence) predicts the perturbed mean. ROWS.json
keeps each decision's episodes, so runs over several map ranges can be pooled. See
models/HISTORY.md, "Session 21".
"""
import copy
import dataclasses
import json
import sys

import numpy as np
import torch

K = 30  # action slots


def summarize(rows: list[dict]) -> None:
    ok = [r for r in rows if r["det"][0] and all(s for s, _ in r["greedy"] + r["alt"])]
    if not ok:
        print(f"decisions {len(rows)}: none with every episode successful")
        return
    n_cont = len(ok[0]["greedy"])
    diffs = np.array([[a[1] - g[1] for g, a in zip(r["greedy"], r["alt"])] for r in ok])
    mean, se = diffs.mean(1), diffs.std(1, ddof=1) / np.sqrt(n_cont)
    det = np.array([r["det"][1] for r in ok])
    sig = np.abs(mean) > 2 * se
    print(f"decisions {len(rows)}, all successful {len(ok)}; mean dD over {n_cont} perturbed continuations beyond 2 SE: "
          f"{sig.sum()} ({(mean[sig] < 0).sum()} for the alternative); |mean dD| median {np.median(np.abs(mean)):.1f}, "
          f"SE median {np.median(se):.1f}; corr(deterministic dD, perturbed mean dD) {np.corrcoef(det, mean)[0, 1]:+.2f}; "
          f"deterministic 'alternative shorter by > 30' on {(det < -30).sum()}, perturbed mean also < 0 on "
          f"{((det < -30) & (mean < 0)).sum()}")


def main() -> None:
    if sys.argv[1] == "--pool":
        summarize([r for f in sys.argv[2:] for r in json.load(open(f))])
        return
    from ir2swarm.policy import load_model
    from ir2swarm.train.config import load_train_config
    from ir2swarm.train.rollout import Rollouts
    from ir2swarm.train.trainer import episode_spec

    torch.set_num_threads(1)
    first, last = (int(x) for x in sys.argv[1].split(":"))
    n_cont = int(sys.argv[2]) if len(sys.argv) > 2 else 4
    temperature = float(sys.argv[3]) if len(sys.argv) > 3 else 0.5
    cfg = load_train_config("configs/train-stage2-branch.yaml",
                            {"bc": {"branch_margin": 0.0}, "seed": 4242, "maps": {"kinds": ["hybrid"]}})
    worker = Rollouts(dataclasses.asdict(cfg))
    worker.set_weights(load_model("models/ir2.pt")[0].state_dict())
    memo = lambda: {id(worker.policy): worker.policy}  # noqa: E731  (deep copies share the network)

    def play_perturbed(env, slots, rng):
        """Take `slots`, then every robot's slot sampled at `temperature` from the seeded rng (the
        same draws whatever slot is taken now: common random numbers) to the end; (success, D)."""
        while True:
            res = env.step(slots)
            if res.done or res.truncated:
                m = env.metrics()
                return bool(m["success"]), m["distance_max"]
            slots, logits = worker.greedy_slots(env, env.observe())
            noise = rng.gumbel(size=(env.n_robots, K))
            for i, row in logits.items():
                slots[i] = int(np.argmax(row.numpy() / temperature + noise[i, : len(row)]))

    rows = []
    for k in range(first, last):
        spec = episode_spec(cfg, k, None)
        base, decisions = worker.greedy_branch_pass(spec)
        drawn = set(worker.branch_draws(spec, decisions)[1][:4])  # 9 episodes each: 4 of run_branch's 12

        def at_decision(j, i, env, preps, slots, logits, k=k, base=base, drawn=drawn):
            if j not in drawn:
                return
            order = [int(a) for a in torch.argsort(logits[i], descending=True) if torch.isfinite(logits[i][a])]
            alt = next(a for a in order if a != slots[i])
            out = {}
            for slot in (slots[i], alt):
                trial = list(slots)
                trial[i] = slot
                out[slot] = [play_perturbed(copy.deepcopy(env, memo()), trial, np.random.default_rng([k, j, m]))
                             for m in range(n_cont)]
            trial = list(slots)
            trial[i] = alt
            det = worker.play_greedy(copy.deepcopy(env, memo()), trial)
            rows.append({"map": k, "det": (bool(det["success"]) and bool(base["success"]),
                                           det["distance_max"] - base["distance_max"]),
                         "greedy": out[slots[i]], "alt": out[alt]})

        worker.greedy_branch_pass(spec, at_decision)
        print(k, base["success"], base["distance_max"], len(drawn), flush=True)
    if len(sys.argv) > 4:
        json.dump(rows, open(sys.argv[4], "w"))
    summarize(rows)


if __name__ == "__main__":
    main()
