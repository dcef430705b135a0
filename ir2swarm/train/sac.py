"""Learners: behaviour cloning and discrete soft actor-critic over the K action slots.

Discrete SAC (Christodoulou 2019): twin Q critics scoring every slot, hard-copied target critics,
the soft value of s' taken in expectation over the policy (no sampling), automatic entropy tuning
toward `target_entropy_scale * ln K`, gradient clipping per network. An optional behaviour-cloning
term keeps the policy near the teacher's slot while the critics are still young after a BC warm
start (`bc_weight`), and `critic_warmup` trains the critics alone first (on the TD target or on
Monte-Carlo returns, `warmup_target`). `kl_weight` keeps the policy near its own warm start
(KL to a frozen copy taken at its first SAC step) instead of near the teacher.
"""

from __future__ import annotations

import copy
import math
from collections import deque

import numpy as np
import torch
from torch.nn import functional as F

from ir2swarm.policy import PolicyNet, TwinCritic, collate, masked_distribution
from ir2swarm.train.config import BCConfig, SACConfig


class SampleBuffer:
    """A FIFO of training items with uniform sampling from a seeded generator."""

    def __init__(self, capacity: int):
        self.items: deque = deque(maxlen=capacity)
        self.added = 0

    def extend(self, items) -> None:
        for it in items:
            self.items.append(it)
            self.added += 1

    def __len__(self) -> int:
        return len(self.items)

    def sample(self, rng: np.random.Generator, n: int) -> list:
        idx = rng.integers(0, len(self.items), size=n)
        return [self.items[i] for i in idx]


class BCLearner:
    def __init__(self, policy: PolicyNet, cfg: BCConfig):
        self.policy, self.cfg = policy, cfg
        self.params = list(policy.parameters())
        self.first_input = cfg.train_inputs_from
        if self.first_input is not None:
            embed = policy.trunk.embed.weight
            if not 0 <= self.first_input < embed.shape[1]:
                raise ValueError(f"bc.train_inputs_from {self.first_input}: the network reads {embed.shape[1]} inputs")
            self.params = [embed]
        self.opt = torch.optim.Adam(self.params, lr=cfg.lr)

    def update(self, batch_items: list) -> dict:
        """One step of cross-entropy toward the labels, the batch run in size-sorted pieces as in
        `SACLearner.update` (the same gradient)."""
        n = len(batch_items)
        self.policy.zero_grad(set_to_none=True)
        loss_sum, correct = 0.0, 0
        for idx in size_sorted_pieces([inp.n_nodes for inp, _ in batch_items], self.cfg.micro_batch):
            inputs, labels = zip(*(batch_items[i] for i in idx))
            logits = self.policy(collate(list(inputs)))
            target = torch.as_tensor(labels, dtype=torch.long)
            loss = F.cross_entropy(logits, target, reduction="sum") / n
            loss.backward()
            loss_sum += loss.item()
            correct += int((logits.argmax(-1) == target).sum())
        if self.first_input is not None:  # Adam moves a weight whose gradient is 0 by exactly 0
            self.policy.trunk.embed.weight.grad[:, : self.first_input] = 0.0
        torch.nn.utils.clip_grad_norm_(self.params, 5.0)
        self.opt.step()
        return {"bc_loss": loss_sum, "bc_acc": correct / n}

    def state_dict(self) -> dict:
        return {"opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.opt.load_state_dict(state["opt"])


class SACLearner:
    def __init__(self, policy: PolicyNet, cfg: SACConfig, n_slots: int):
        self.policy, self.cfg = policy, cfg
        self.critic = TwinCritic(policy.cfg)
        self.target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(float(cfg.init_log_alpha), requires_grad=True)
        self.target_entropy = cfg.target_entropy_scale * math.log(n_slots)
        self.pi_opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
        self.q_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr if cfg.critic_lr is None else cfg.critic_lr)
        self.a_opt = torch.optim.Adam([self.log_alpha], lr=cfg.alpha_lr)
        self.anchor: PolicyNet | None = None  # `kl_weight`: the policy at its first SAC step
        self.updates = 0

    def update(self, items: list) -> dict:
        """One gradient step of the critics, then (past `critic_warmup`) of the policy and alpha, on
        the whole batch. The batch is run in `micro_batch`-sized pieces of similar node counts (the
        losses are sums over the batch / its size, so the gradient is the whole batch's): each piece
        is padded only to its own largest graph instead of the batch's."""
        cfg = self.cfg
        n = len(items)
        pieces = size_sorted_pieces([t["obs"].n_nodes for t in items], cfg.micro_batch)
        alpha = self.log_alpha.exp().detach()
        warming = self.updates < cfg.critic_warmup
        policy_step = not warming and (self.updates - cfg.critic_warmup) % cfg.policy_every == 0

        self.q_opt.zero_grad()
        batches, q_loss, q_sum, cql_sum = [], 0.0, 0.0, 0.0
        for idx in pieces:
            part = [items[i] for i in idx]
            s = collate([t["obs"] for t in part])
            a = torch.as_tensor([t["action"] for t in part], dtype=torch.long)
            with torch.no_grad():
                if warming and cfg.warmup_target == "mc":
                    y = torch.as_tensor([t["return"] for t in part], dtype=torch.float32)
                else:
                    s2 = collate([t["next"] for t in part])
                    r = torch.as_tensor([t["reward"] for t in part], dtype=torch.float32)
                    done = torch.as_tensor([t["done"] for t in part], dtype=torch.float32)
                    p2, logp2 = masked_distribution(self.policy(s2))
                    tq1, tq2 = self.target(s2)
                    tq = torch.minimum(tq1, tq2).masked_fill(~s2["slot_mask"], 0.0)
                    v2 = (p2 * (tq - alpha * logp2)).sum(-1)
                    y = r + cfg.gamma * (1.0 - done) * v2
            q1, q2 = self.critic(s)
            q1a, q2a = q1.gather(1, a[:, None])[:, 0], q2.gather(1, a[:, None])[:, 0]
            loss = (F.mse_loss(q1a, y, reduction="sum") + F.mse_loss(q2a, y, reduction="sum")) / n
            if cfg.cql_weight > 0:
                mask = s["slot_mask"]
                gap = sum((qi.masked_fill(~mask, float("-inf")).logsumexp(-1) - qa).sum() for qi, qa in ((q1, q1a), (q2, q2a)))
                loss = loss + cfg.cql_weight * gap / n
                cql_sum += gap.item() / 2
            loss.backward()
            q_loss += loss.item()
            q_sum += q1a.sum().item()
            batches.append((part, s))
        torch.nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.critic_clip)
        self.q_opt.step()

        out = {"q_loss": q_loss, "q_mean": q_sum / n, "alpha": alpha.item()}
        if cfg.cql_weight > 0:
            out["cql_gap"] = cql_sum / n  # mean logsumexp Q - Q(s, a) over the two critics
        if policy_step:
            if cfg.kl_weight > 0 and self.anchor is None:
                self.anchor = copy.deepcopy(self.policy).requires_grad_(False)
            n_labelled = sum(t["label"] >= 0 for t in items) if cfg.bc_weight > 0 else 0
            self.pi_opt.zero_grad()
            pi_loss_sum, kl_sum, entropies = 0.0, 0.0, []
            for part, s in batches:
                logits = self.policy(s)
                p, logp = masked_distribution(logits)
                with torch.no_grad():
                    q1, q2 = self.critic(s)  # the critics as just updated
                    q = torch.minimum(q1, q2).masked_fill(~s["slot_mask"], 0.0)
                loss = (p * (alpha * logp - q)).sum(-1).sum() / n
                if n_labelled:
                    labels = torch.as_tensor([t["label"] for t in part], dtype=torch.long)
                    keep = labels >= 0
                    if keep.any():
                        loss = loss + cfg.bc_weight * F.cross_entropy(logits[keep], labels[keep], reduction="sum") / n_labelled
                if cfg.kl_weight > 0:  # the anchor exists: taken above
                    with torch.no_grad():
                        _, logp0 = masked_distribution(self.anchor(s))
                    kl = (p * (logp - logp0)).sum(-1).sum() / n  # masked slots: p = 0 there
                    loss = loss + cfg.kl_weight * kl
                    kl_sum += kl.item()
                loss.backward()
                pi_loss_sum += loss.item()
                entropies.append(-(p * logp).sum(-1).detach())
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.policy_clip)
            self.pi_opt.step()
            entropy = torch.cat(entropies)
            a_loss = -(self.log_alpha * (self.target_entropy - entropy)).mean()
            self.a_opt.zero_grad()
            a_loss.backward()
            self.a_opt.step()
            out.update({"pi_loss": pi_loss_sum, "entropy": entropy.mean().item()})
            if cfg.kl_weight > 0:
                out["kl_anchor"] = kl_sum
        self.updates += 1
        if self.updates % cfg.target_copy_every == 0:
            self.target.load_state_dict(self.critic.state_dict())
        return out

    def state_dict(self) -> dict:
        return {"critic": self.critic.state_dict(), "target": self.target.state_dict(),
                "log_alpha": self.log_alpha.detach().clone(), "pi_opt": self.pi_opt.state_dict(),
                "q_opt": self.q_opt.state_dict(), "a_opt": self.a_opt.state_dict(), "updates": self.updates,
                "anchor": self.anchor.state_dict() if self.anchor is not None else None}

    def load_state_dict(self, state: dict) -> None:
        self.critic.load_state_dict(state["critic"])
        self.target.load_state_dict(state["target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.pi_opt.load_state_dict(state["pi_opt"])
        self.q_opt.load_state_dict(state["q_opt"])
        self.a_opt.load_state_dict(state["a_opt"])
        self.updates = int(state["updates"])
        self.anchor = None
        if state.get("anchor") is not None:  # the warm start, not the policy at resume time
            self.anchor = copy.deepcopy(self.policy).requires_grad_(False)
            self.anchor.load_state_dict(state["anchor"])


def size_sorted_pieces(sizes: list[int], piece: int) -> list[np.ndarray]:
    """Indices 0..len(sizes)-1 in pieces of at most `piece` (0: one piece), smallest sizes first,
    so each piece pads to a node count near its members' (ties keep their order)."""
    order = np.argsort(np.asarray(sizes), kind="stable")
    if piece <= 0 or piece >= len(order):
        return [order]
    return [order[i:i + piece] for i in range(0, len(order), piece)]


def add_returns(transitions: list[dict], gamma: float) -> None:
    """Set each transition's "return": the discounted sum of its robot's rewards from it to the
    end of the episode (`warmup_target: mc`). Transitions carry "robot" and come in time order per
    robot, as a rollout appends them. A truncated episode's return stops at its last step."""
    by_robot: dict[int, list[dict]] = {}
    for t in transitions:
        by_robot.setdefault(t["robot"], []).append(t)
    for items in by_robot.values():
        g = 0.0
        for t in reversed(items):
            g = t["reward"] + gamma * g
            t["return"] = g


class CriticGreedy(torch.nn.Module):
    """Twin critics read as a policy's logits: min(Q1, Q2) per slot, -inf where the slot is empty.
    Played greedily, it shows whether the critics' slot preferences are good moves
    (`scripts/critic_probe.py`, `scripts/cql_probe.py`)."""

    def __init__(self, critic: TwinCritic):
        super().__init__()
        self.critic = critic

    def forward(self, batch: dict) -> torch.Tensor:
        q1, q2 = self.critic(batch)
        return torch.minimum(q1, q2).masked_fill(~batch["slot_mask"], float("-inf"))
