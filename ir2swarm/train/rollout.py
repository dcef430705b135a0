"""Rollout workers: run whole episodes with the current weights and hand back what the learner needs.

`Rollouts` is a plain class; `ir2swarm.train.trainer` wraps it as a Ray actor (`num_cpus=1`) or
calls it in-process (`workers: 0`, tests). Modes:
  dagger  the student acts greedily, the teacher drives each robot's step with probability beta;
          every observation comes back with the teacher's slot (the DAgger relabelling)
  sac     actions sampled from the policy; transitions (s, a, r, s', done) come back, with the
          teacher's slot where a teacher is configured (for an optional BC term)
  greedy  no learning data: the policy's greedy episode and its metrics (validation)
  select  several episodes on the same map and starts (`bc.select`: the teacher driving, the
          student greedy, the student sampled at a temperature), ranked by success, then the
          least D. `select_rule: best` clones the best one's moves (the teacher's own where it
          won); `improve` keeps DAgger on the greedy episode and adds a sampled episode's moves
          where it beat both the teacher and the greedy student (expert iteration: selection is
          a policy-improvement step that imitation of the teacher alone is not)
  branch  policy improvement by rollouts (Bertsekas' rollout algorithm, with the simulator as the
          model): the student's greedy episode, then some of its decisions re-played from a copy of
          the simulator with other slots, everyone greedy after; each such decision is labelled
          with the slot whose episode scored best (`bc.branch_*`). No teacher: the labels can go
          past any planner the student imitated, one decision at a time
"""

from __future__ import annotations

import copy
import time

import numpy as np
import torch

from ir2swarm.eval.episode import alone_steps, split_windows
from ir2swarm.maps import generate, load_map
from ir2swarm.policy import PolicyNet, collate, net_config
from ir2swarm.train.config import TrainConfig, parse_candidate
from ir2swarm.train.env import SwarmEnv
from ir2swarm.train.sac import add_returns


def map_name(spec: dict) -> str:
    return spec.get("path") or f"{spec['kind']}-{spec['map_seed']}"


def load_episode_map(spec: dict):
    return load_map(spec["path"]) if "path" in spec else generate(spec["kind"], int(spec["map_seed"]))


class Rollouts:
    def __init__(self, cfg_dict: dict, worker_id: int = 0):
        from ir2swarm.config import from_dict

        torch.set_num_threads(1)
        self.cfg: TrainConfig = from_dict(TrainConfig, cfg_dict)
        self.worker_id = worker_id
        self.policy = PolicyNet(net_config(self.cfg.network))
        self.policy.eval()

    def set_weights(self, state: dict) -> None:
        self.policy.load_state_dict(state)

    def run(self, spec: dict, state: dict | None = None) -> dict:
        if state is not None:
            self.set_weights(state)
        if spec["mode"] == "select":
            return self.run_select(spec)
        if spec["mode"] == "branch":
            return self.run_branch(spec)
        t0 = time.perf_counter()
        mode = spec["mode"]
        cfg = self.cfg
        teacher = cfg.bc.teacher if mode in ("dagger", "sac") and cfg.bc.teacher else None
        env_cfg = cfg.env_config(spec.get("max_steps"), spec.get("kind"))
        env = SwarmEnv(env_cfg, cfg.reward, teacher=teacher, map_surplus=cfg.map_surplus, policy=self.policy)
        rng = np.random.default_rng(spec["seed"])
        # the episode's own stream for SAC's sampled actions: an episode is a function of the
        # weights and its spec, whichever actor runs it and whether the run was resumed
        actions_rng = torch.Generator().manual_seed(int(spec["seed"]))
        preps = env.reset(load_episode_map(spec), int(spec["n_robots"]), int(spec["seed"]))
        samples, transitions = [], []
        pending: list[dict | None] = [None] * env.n_robots  # each robot's transition awaiting its s'
        beta = float(spec.get("beta", 0.0))
        ret = np.zeros(env.n_robots)
        agree = decisions = 0
        linked: list[list[bool]] = []  # per step, robot has a link (for bc.split_weight)
        where: list[tuple[int, int, int]] = []  # each sample's (step, robot, student's slot)
        while True:
            linked.append([bool(v.connected) for v in env.views])
            # SAC learns from the action set the robot has (no idle stays): the mask travels in the input
            inputs = [None if p is None else s.action_input(p) if mode == "sac" else p.inputs
                      for s, p in zip(env.students, preps)]
            live = [i for i, x in enumerate(inputs) if x is not None]
            slots = [0] * env.n_robots
            if live:
                logits = self.allowed_logits(env, preps, live, [inputs[i] for i in live])
                if mode == "sac":
                    probs = torch.softmax(logits, dim=-1)
                    picks = torch.multinomial(probs, 1, generator=actions_rng).squeeze(-1).tolist()
                else:
                    picks = logits.argmax(-1).tolist()
                for i, a in zip(live, picks):
                    slots[i] = int(a)
            labels = list(env.labels)  # this observation's teacher slots (observe() below replaces them)
            use_teacher = [bool(teacher) and mode == "dagger" and rng.random() < beta for _ in range(env.n_robots)]
            for i in live:
                if teacher and policy_decides(preps[i]):
                    samples.append((inputs[i], labels[i]))
                    where.append((len(linked) - 1, i, slots[i]))
                    agree += int(slots[i] == labels[i])
                decisions += 1
            res = env.step(slots, use_teacher)
            ret += res.rewards
            end = res.done or res.truncated
            if not res.done:
                preps = env.observe()  # also after truncation: s' to bootstrap from
            if mode == "sac":
                for i in live:
                    if pending[i] is not None:  # s' of the previous transition is this step's s
                        transitions.append(pending[i] | {"next": inputs[i]})
                    pending[i] = {"obs": inputs[i], "action": slots[i], "reward": float(res.rewards[i]), "robot": i,
                                  "done": bool(res.done),
                                  "label": labels[i] if teacher and inputs[i].slot_mask[labels[i]] else -1}
            if end:
                break
        if mode == "sac":
            for i, p in enumerate(pending):
                if p is not None:
                    # done: no bootstrap; truncated: bootstrap from the last observation seen
                    last = preps[i].inputs if preps[i] is not None and not p["done"] else p["obs"]
                    transitions.append(p | {"next": last})
            add_returns(transitions, cfg.sac.gamma)
        split_samples = 0
        if mode == "dagger" and cfg.bc.split_weight > 0:
            samples, split_samples = self.weight_splits(samples, where, np.array(linked))
        metrics = env.metrics()
        metrics.update({"return": float(ret.mean()), "decisions": decisions, "n_robots": env.n_robots,
                        "split_samples": split_samples,
                        "teacher_agreement": agree / decisions if teacher and decisions else None,
                        "wall_s": time.perf_counter() - t0, "map": map_name(spec)})
        return {"spec": spec, "metrics": metrics, "samples": samples, "transitions": transitions}

    def weight_splits(self, samples: list, where: list, linked: np.ndarray) -> tuple[list, int]:
        """`bc.split_weight` copies of each DAgger sample among the decisions that start a long
        split (`split_windows`); the others once, labelled by the teacher or (`label_elsewhere:
        student`) by the student's own greedy slot. Returns the samples and how many were split ones."""
        b = self.cfg.bc
        mask = split_windows(linked, b.split_long, b.split_window)
        out, n_split = [], 0
        for (inp, label), (t, i, own) in zip(samples, where):
            if mask[t, i]:
                out.extend([(inp, label)] * b.split_weight)
                n_split += 1
            else:
                out.append((inp, own if b.label_elsewhere == "student" else label))
        return out, n_split

    def allowed_logits(self, env: SwarmEnv, preps: list, live: list[int], inputs: list) -> torch.Tensor:
        """The policy's logits for the `live` robots, batched, with the slots each may not take
        now closed (`IR2Planner.allowed`)."""
        with torch.no_grad():
            logits = self.policy(collate(inputs))
            return torch.stack([env.students[i].allowed(row, preps[i]) for i, row in zip(live, logits)])

    # -- best-of-N episodes (expert iteration) ----------------------------------------------------
    def run_select(self, spec: dict) -> dict:
        t0 = time.perf_counter()
        names = self.cfg.bc.select
        improve = self.cfg.bc.select_rule == "improve"
        played = [self.play(spec, how, k, labelled=improve and how == "greedy") for k, how in enumerate(names)]
        scores = [episode_score(m) for _, m in played]
        best = max(range(len(played)), key=lambda k: scores[k])
        if improve:
            # DAgger on the greedy episode, plus a sampled episode's own moves where it beat both
            # the teacher and the greedy student on this map
            greedy = names.index("greedy")
            samples, metrics = played[greedy]
            if parse_candidate(names[best])[0] == "student":
                samples = samples + played[best][0]
        else:
            samples, metrics = played[best]
        metrics = dict(metrics)
        metrics.update({"winner": names[best], "winner_index": best,
                        "candidates_distance": [m["distance_max"] for _, m in played],
                        "candidates_success": [m["success"] for _, m in played],
                        "candidates_explored_min": [min(m["explored"]) for _, m in played],
                        "wall_s": time.perf_counter() - t0})
        return {"spec": spec, "metrics": metrics, "samples": samples, "transitions": []}

    def play(self, spec: dict, how: str, index: int, labelled: bool = False) -> tuple[list, dict]:
        """One episode driven by `how` ("teacher", "greedy" or "sample:T"); returns the
        (observation, slot taken) pairs of every robot's decisions (`labelled`: the teacher's slot
        instead, DAgger's relabelling) and the episode's metrics."""
        cfg = self.cfg
        driver, temperature = parse_candidate(how)
        env = SwarmEnv(cfg.env_config(spec.get("max_steps"), spec.get("kind")), cfg.reward,
                       teacher=cfg.bc.teacher if driver == "teacher" or labelled else None, map_surplus=cfg.map_surplus,
                       policy=self.policy)
        rng = np.random.default_rng([int(spec["seed"]), index])
        preps = env.reset(load_episode_map(spec), int(spec["n_robots"]), int(spec["seed"]))
        samples = []
        agree = 0
        ret = np.zeros(env.n_robots)
        while True:
            live = [i for i, p in enumerate(preps) if p is not None]
            slots = [0] * env.n_robots
            if driver == "teacher":
                for i in live:
                    slots[i] = env.labels[i]
            elif live:
                logits = self.allowed_logits(env, preps, live, [preps[i].inputs for i in live])
                scores = logits.numpy().astype(np.float64)
                if temperature > 0:  # Gumbel-max: a sample of softmax(logits / T) from the seeded rng
                    scores = scores / temperature + rng.gumbel(size=scores.shape)
                for i, a in zip(live, scores.argmax(-1).tolist()):
                    slots[i] = int(a)
            taken = env.labels if labelled else slots
            samples.extend((preps[i].inputs, taken[i]) for i in live if policy_decides(preps[i]))
            agree += sum(int(slots[i] == env.labels[i]) for i in live) if labelled else 0
            res = env.step(slots, [driver == "teacher"] * env.n_robots)
            ret += res.rewards
            if res.done or res.truncated:
                break
            preps = env.observe()
        metrics = env.metrics()
        metrics.update({"return": float(ret.mean()), "decisions": len(samples), "n_robots": env.n_robots,
                        "teacher_agreement": agree / len(samples) if labelled and samples else None,
                        "map": map_name(spec)})
        return samples, metrics

    # -- policy improvement by branch rollouts ----------------------------------------------------
    def run_branch(self, spec: dict) -> dict:
        """The greedy episode twice: the first pass finds the decisions that may be branched (the
        policy's own, with a second slot open, by a robot out of contact for >= bc.branch_alone
        steps) and draws `bc.branch_states` of them; the replay (the simulator and the greedy policy
        are deterministic, so it is the same episode) copies the whole environment at each drawn
        decision and plays every alternative slot to the end of the episode. The greedy slot's
        score is the episode's own. Returns (observation, best slot) for the drawn decisions and
        (observation, greedy slot) for `bc.branch_anchor` others."""
        t0 = time.perf_counter()
        b = self.cfg.bc
        first_metrics, decisions = self.greedy_branch_pass(spec)
        eligible, drawn, anchors = self.branch_draws(spec, decisions)
        drawn, anchors = set(drawn), set(anchors)
        base = episode_score(first_metrics)
        samples, gains, labelled = [], [], []
        counts = {"branches": 0, "mismatched": 0}

        def at_decision(k: int, i: int, env: SwarmEnv, preps: list, slots: list[int], logits_of: dict) -> None:
            if k >= len(decisions) or decisions[k][1] != i:  # the replay left the first pass's episode
                counts["mismatched"] += 1
                return
            # the label is a slot the robot may take now: the inputs carry that action set (as SAC's
            # do), so cross-entropy does not push down a closed slot the raw logits rank first
            inputs = env.students[i].action_input(preps[i])
            if k in anchors:
                samples.append((inputs, slots[i]))
            if k not in drawn:
                return
            row = logits_of[i]
            order = [int(a) for a in torch.argsort(row, descending=True).tolist() if torch.isfinite(row[a])]
            best_slot, best_score, best_d = slots[i], base, first_metrics["distance_max"]
            tried = {}
            for alt in [a for a in order if a != slots[i]][: b.branch_slots]:
                env2 = copy.deepcopy(env, {id(self.policy): self.policy})
                trial = list(slots)
                trial[i] = alt
                m = self.play_greedy(env2, trial)
                counts["branches"] += 1
                tried[alt] = (bool(m["success"]), m["distance_max"], min(m["explored"]))
                both_succeed = m["success"] and best_score[0]
                if episode_score(m) > best_score and (not both_succeed or m["distance_max"] < best_d - b.branch_margin):
                    best_slot, best_score, best_d = alt, episode_score(m), m["distance_max"]
            if best_slot != slots[i]:
                gains.append(first_metrics["distance_max"] - best_d)
            samples.append((inputs, best_slot))
            labelled.append({"step": decisions[k][0], "robot": i, "greedy": slots[i], "label": best_slot, "tried": tried})

        metrics = self.greedy_branch_pass(spec, at_decision)[0]
        metrics.update({"relabelled": len(gains), "branched": len(drawn), "eligible": len(eligible), **counts,
                        "replay_matches": metrics["distance_max"] == first_metrics["distance_max"] and not counts["mismatched"],
                        "relabel_gain_mean": float(np.mean(gains)) if gains else 0.0,
                        "decisions": len(samples), "labelled": labelled, "wall_s": time.perf_counter() - t0})
        return {"spec": spec, "metrics": metrics, "samples": samples, "transitions": []}

    def branch_draws(self, spec: dict, decisions: list) -> tuple[list[int], list[int], list[int]]:
        """Indices into the greedy pass's `decisions`: the eligible ones, `bc.branch_states` of
        them drawn (in draw order) and `bc.branch_anchor` of the rest, from the episode's seed."""
        b = self.cfg.bc
        rng = np.random.default_rng([int(spec["seed"]), 0xB4A])
        eligible = [k for k, (_, _, ok) in enumerate(decisions) if ok]
        drawn = rng.choice(eligible, size=min(b.branch_states, len(eligible)), replace=False).tolist() if eligible else []
        taken = set(drawn)
        rest = [k for k in range(len(decisions)) if k not in taken]
        anchors = rng.choice(rest, size=min(b.branch_anchor, len(rest)), replace=False).tolist() if rest else []
        return eligible, drawn, anchors

    def greedy_branch_pass(self, spec: dict, at_decision=None) -> tuple[dict, list]:
        """The student's greedy episode on `spec`; its decisions in order as (step, robot,
        eligible for a branch), each handed to `at_decision(k, robot, env, preps, slots, logits)`
        before the step is taken (`logits`: robot -> its allowed logits; the step takes `slots` as
        the hook leaves them)."""
        cfg = self.cfg
        env = SwarmEnv(cfg.env_config(spec.get("max_steps"), spec.get("kind")), cfg.reward, map_surplus=cfg.map_surplus,
                       policy=self.policy)
        preps = env.reset(load_episode_map(spec), int(spec["n_robots"]), int(spec["seed"]))
        alone = [0] * env.n_robots
        decisions: list[tuple[int, int, bool]] = []
        ret = np.zeros(env.n_robots)
        while True:
            slots, logits_of = self.greedy_slots(env, preps)
            for i in logits_of:
                if policy_decides(preps[i]):
                    open_slots = int(torch.isfinite(logits_of[i]).sum())
                    decisions.append((env.sim.step_count, i, open_slots > 1 and alone[i] >= self.cfg.bc.branch_alone))
                    if at_decision is not None:
                        at_decision(len(decisions) - 1, i, env, preps, slots, logits_of)
            res = env.step(slots)
            ret += res.rewards
            alone = alone_steps(alone, res.info.components)
            if res.done or res.truncated:
                break
            preps = env.observe()
        metrics = env.metrics()
        metrics.update({"return": float(ret.mean()), "n_robots": env.n_robots, "teacher_agreement": None, "map": map_name(spec)})
        return metrics, decisions

    def play_greedy(self, env: SwarmEnv, slots: list[int]) -> dict:
        """Take `slots` now, then the greedy policy for every robot to the end; the episode's metrics."""
        while True:
            res = env.step(slots)
            if res.done or res.truncated:
                return env.metrics()
            slots, _ = self.greedy_slots(env, env.observe())

    def greedy_slots(self, env: SwarmEnv, preps: list) -> tuple[list[int], dict]:
        """Every robot's greedy slot (0 where it has no decision) and robot -> its allowed logits."""
        live = [i for i, p in enumerate(preps) if p is not None]
        slots = [0] * env.n_robots
        if not live:
            return slots, {}
        logits = self.allowed_logits(env, preps, live, [preps[i].inputs for i in live])
        for i, row in zip(live, logits):
            slots[i] = int(row.argmax())
        return slots, dict(zip(live, logits))


def policy_decides(prep) -> bool:
    """Whether the network makes this decision: not where a planner rule takes the robot's move
    (`Prepared.rule_slot`: handover, return, commitment, unpacking). Cloning those states would only
    teach the teacher's choice where the network never chooses (pursuit's labels there are mostly "stay")."""
    return prep.rule_slot < 0


def episode_score(m: dict) -> tuple:
    """Order of episodes for selection: success, then the least D; failures by their worst robot's map."""
    return (bool(m["success"]), -m["distance_max"] if m["success"] else min(m["explored"]))
