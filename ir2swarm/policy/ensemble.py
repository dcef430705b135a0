"""An ensemble of policies: the mean of the members' action distributions.

Weight averaging (`average_models`, a "soup") needs members of one loss basin with one input set;
an ensemble averages in output space, so members may read different inputs (each reads its first
`n_features` columns of the same observation) and come from different runs. It returns
log(mean_m softmax(logits_m)): a distribution the planner uses exactly like one network's logits
(greedy argmax, sampling, the `spread` penalty, closed slots at -inf). It is for inference only:
training keeps one PolicyNet.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ir2swarm.policy.network import NetConfig, PolicyNet


class EnsemblePolicy(nn.Module):
    def __init__(self, members: list[PolicyNet]):
        super().__init__()
        if len(members) < 2:
            raise ValueError("an ensemble needs at least two member policies")
        self.members = nn.ModuleList(members)
        # the widest member's config: what callers read (`cfg.n_features` says which inputs to build)
        self.cfg: NetConfig = max((m.cfg for m in members), key=lambda c: c.n_features)

    def forward(self, batch: dict) -> torch.Tensor:
        logp = torch.stack([torch.log_softmax(m(batch), dim=-1) for m in self.members])  # [M, B, K]
        return torch.logsumexp(logp, dim=0) - math.log(len(self.members))  # empty slots stay -inf
