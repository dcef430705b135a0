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
        inputs, labels = zip(*batch_items)
        logits = self.policy(collate(list(inputs)))
        target = torch.as_tensor(labels, dtype=torch.long)
        loss = F.cross_entropy(logits, target)
        self.policy.zero_grad(set_to_none=True)
        loss.backward()
        if self.first_input is not None:  # Adam moves a weight whose gradient is 0 by exactly 0
            self.policy.trunk.embed.weight.grad[:, : self.first_input] = 0.0
        torch.nn.utils.clip_grad_norm_(self.params, 5.0)
        self.opt.step()
        acc = (logits.argmax(-1) == target).float().mean()
        return {"bc_loss": loss.item(), "bc_acc": acc.item()}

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
        cfg = self.cfg
        s = collate([t["obs"] for t in items])
        s2 = collate([t["next"] for t in items])
        a = torch.as_tensor([t["action"] for t in items], dtype=torch.long)
        r = torch.as_tensor([t["reward"] for t in items], dtype=torch.float32)
        done = torch.as_tensor([t["done"] for t in items], dtype=torch.float32)
        alpha = self.log_alpha.exp().detach()

        warming = self.updates < cfg.critic_warmup
        with torch.no_grad():
            if warming and cfg.warmup_target == "mc":
                y = torch.as_tensor([t["return"] for t in items], dtype=torch.float32)
            else:
                p2, logp2 = masked_distribution(self.policy(s2))
                tq1, tq2 = self.target(s2)
                tq = torch.minimum(tq1, tq2).masked_fill(~s2["slot_mask"], 0.0)
                v2 = (p2 * (tq - alpha * logp2)).sum(-1)
                y = r + cfg.gamma * (1.0 - done) * v2
        q1, q2 = self.critic(s)
        q1a, q2a = q1.gather(1, a[:, None])[:, 0], q2.gather(1, a[:, None])[:, 0]
        q_loss = F.mse_loss(q1a, y) + F.mse_loss(q2a, y)
        self.q_opt.zero_grad()
        q_loss.backward()
        torch.nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.critic_clip)
        self.q_opt.step()

        out = {"q_loss": q_loss.item(), "q_mean": q1a.mean().item(), "alpha": alpha.item()}
        if not warming:
            if cfg.kl_weight > 0 and self.anchor is None:
                self.anchor = copy.deepcopy(self.policy).requires_grad_(False)
            logits = self.policy(s)
            p, logp = masked_distribution(logits)
            with torch.no_grad():
                q1, q2 = self.critic(s)
                q = torch.minimum(q1, q2).masked_fill(~s["slot_mask"], 0.0)
            pi_loss = (p * (alpha * logp - q)).sum(-1).mean()
            labels = torch.as_tensor([t["label"] for t in items], dtype=torch.long)
            if cfg.bc_weight > 0 and (labels >= 0).any():
                keep = labels >= 0
                pi_loss = pi_loss + cfg.bc_weight * F.cross_entropy(logits[keep], labels[keep])
            if cfg.kl_weight > 0:  # the anchor exists: taken above
                with torch.no_grad():
                    _, logp0 = masked_distribution(self.anchor(s))
                kl = (p * (logp - logp0)).sum(-1).mean()  # masked slots: p = 0 there
                pi_loss = pi_loss + cfg.kl_weight * kl
                out["kl_anchor"] = kl.item()
            self.pi_opt.zero_grad()
            pi_loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.policy_clip)
            self.pi_opt.step()
            entropy = -(p * logp).sum(-1).detach()
            a_loss = -(self.log_alpha * (self.target_entropy - entropy)).mean()
            self.a_opt.zero_grad()
            a_loss.backward()
            self.a_opt.step()
            out.update({"pi_loss": pi_loss.item(), "entropy": entropy.mean().item()})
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
