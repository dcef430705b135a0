"""The IR2 attention network: graph encoder, current-node decoder, pointer policy and slot critics.

Shapes (B graphs padded to the batch's largest node count N, K action slots):
  features  float [B, N, F]   node features (ir2swarm.policy.batch.INPUT_FEATURES; the first
                              n_features are read, F may be larger)
  adj       bool  [B, N, N]   graph adjacency with self loops (a padded node sees only itself)
  node_mask bool  [B, N]      True for real nodes
  current   long  [B]         index of the robot's node
  slots     long  [B, K]      action set (node indices, current node first), padding -> 0
  slot_mask bool  [B, K]      True for a real action

The encoder's self-attention is masked by the graph adjacency (self loops included), as in the
paper (a dense boolean mask through torch's fused attention: on this CPU, for the 100-600 node
graphs met here, it beat gathering neighbour lists by 5x, measured in the same run). The decoder's current node attends to every real
node of the graph; the pointer scores each action slot with a single head, logits clipped by
`clip * tanh` (clip = 10).

Presets: "paper" is the authors' network (dim 128, 6 encoder layers, 8 heads, feed-forward 512,
1 decoder layer); "small" (dim 64, 3 layers, 4 heads, feed-forward 256) is what this project
trains on CPU (see models/README.md for the measurement behind the choice).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F


@dataclass(frozen=True)
class NetConfig:
    n_features: int = 11  # the first n of ir2swarm.policy.batch.INPUT_FEATURES (8: models before the goal
    # features; 12 reads claim_lower too)
    dim: int = 128
    encoder_layers: int = 6
    heads: int = 8
    ff_dim: int = 512
    decoder_layers: int = 1
    logit_clip: float = 10.0

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS = {
    "paper": NetConfig(),
    "small": NetConfig(dim=64, encoder_layers=3, heads=4, ff_dim=256),
    # "small" before the goal features (sessions 5-7: 8 inputs), so those runs stay resumable
    "small-8": NetConfig(n_features=8, dim=64, encoder_layers=3, heads=4, ff_dim=256),
    # "small" reading claim_lower (session 18), widened from an 11-input model by `init_from`
    "small-12": NetConfig(n_features=12, dim=64, encoder_layers=3, heads=4, ff_dim=256),
    # "small" reading `allocated` too (session 22), widened from a 12-input model by `init_from`
    "small-13": NetConfig(n_features=13, dim=64, encoder_layers=3, heads=4, ff_dim=256),
    # "small" reading `near_team` too (session 23)
    "small-14": NetConfig(n_features=14, dim=64, encoder_layers=3, heads=4, ff_dim=256),
    "tiny": NetConfig(dim=16, encoder_layers=1, heads=2, ff_dim=32),  # tests only
}


def net_config(preset: str | dict | NetConfig) -> NetConfig:
    if isinstance(preset, NetConfig):
        return preset
    if isinstance(preset, dict):
        return NetConfig(**preset)
    if preset not in PRESETS:
        raise ValueError(f"unknown network preset {preset!r} (available: {', '.join(PRESETS)})")
    return PRESETS[preset]


class FeedForward(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(dim, hidden), nn.ReLU(), nn.Linear(hidden, dim))

    def forward(self, x):
        return self.net(x)


class GraphAttention(nn.Module):
    """Multi-head self-attention in which a node attends only to its graph neighbours (and itself)."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} is not divisible by heads {heads}")
        self.heads, self.head_dim = heads, dim // heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, h, bias):
        """bias: float [B, 1, N, N], 0 on edges and -inf elsewhere (see `attention_bias`)."""
        b, n, d = h.shape
        q, k, v = self.qkv(h).view(b, n, 3, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)  # [B, H, N, hd]
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=bias)
        return self.out(o.transpose(1, 2).reshape(b, n, d))


def attention_bias(adj: torch.Tensor) -> torch.Tensor:
    """Additive mask for fused attention, built once per batch: a float mask runs ~4x faster than a
    boolean one through torch's CPU attention kernels (measured, batch 64 x 260 nodes, fwd + bwd)."""
    return torch.zeros(adj.shape, dtype=torch.float32, device=adj.device).masked_fill_(~adj, float("-inf"))[:, None]


class EncoderLayer(nn.Module):
    """Pre-norm: h + attn(LN(h)), then h + FF(LN(h))."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(cfg.dim), nn.LayerNorm(cfg.dim)
        self.attn = GraphAttention(cfg.dim, cfg.heads)
        self.ff = FeedForward(cfg.dim, cfg.ff_dim)

    def forward(self, h, bias):
        h = h + self.attn(self.norm1(h), bias)
        return h + self.ff(self.norm2(h))


class DecoderLayer(nn.Module):
    """The current node (query) attends to every real node of the encoded graph."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.heads, self.head_dim = cfg.heads, cfg.dim // cfg.heads
        self.norm_q, self.norm_kv, self.norm_ff = nn.LayerNorm(cfg.dim), nn.LayerNorm(cfg.dim), nn.LayerNorm(cfg.dim)
        self.q = nn.Linear(cfg.dim, cfg.dim)
        self.kv = nn.Linear(cfg.dim, 2 * cfg.dim)
        self.out = nn.Linear(cfg.dim, cfg.dim)
        self.ff = FeedForward(cfg.dim, cfg.ff_dim)

    def forward(self, q, enc, node_bias):
        """q [B, 1, d]; enc [B, N, d]; node_bias float [B, 1, 1, N] (0 on real nodes, -inf on padding)."""
        b, n, d = enc.shape
        k, v = self.kv(self.norm_kv(enc)).view(b, n, 2, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        qh = self.q(self.norm_q(q)).view(b, 1, self.heads, self.head_dim).transpose(1, 2)
        o = F.scaled_dot_product_attention(qh, k, v, attn_mask=node_bias)  # [B, H, 1, hd]
        q = q + self.out(o.transpose(1, 2).reshape(b, 1, d))
        return q + self.ff(self.norm_ff(q))


class GraphTrunk(nn.Module):
    """Embedding + encoder + decoder: returns (h_hat [B, d], slot features [B, K, d])."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Linear(cfg.n_features, cfg.dim)
        self.encoder = nn.ModuleList(EncoderLayer(cfg) for _ in range(cfg.encoder_layers))
        self.enc_norm = nn.LayerNorm(cfg.dim)
        self.decoder = nn.ModuleList(DecoderLayer(cfg) for _ in range(cfg.decoder_layers))
        self.project = nn.Linear(2 * cfg.dim, cfg.dim)

    def forward(self, batch: dict):
        h = self.embed(batch["features"][..., : self.cfg.n_features])
        bias = attention_bias(batch["adj"])
        for layer in self.encoder:
            h = layer(h, bias)
        h = self.enc_norm(h)
        rows = torch.arange(h.shape[0], device=h.device)
        h_c = h[rows, batch["current"]][:, None]  # [B, 1, d]
        q = h_c
        node_bias = attention_bias(batch["node_mask"][:, None])  # [B, 1, 1, N]
        for layer in self.decoder:
            q = layer(q, h, node_bias)
        h_hat = self.project(torch.cat([q, h_c], dim=-1))[:, 0]  # [B, d]
        h_slots = torch.gather(h, 1, batch["slots"][..., None].expand(-1, -1, h.shape[-1]))  # [B, K, d]
        return h_hat, h_slots


class PolicyNet(nn.Module):
    """Pointer over the K action slots: logits [B, K], -inf where the slot is empty."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        self.trunk = GraphTrunk(cfg)
        self.w_q = nn.Linear(cfg.dim, cfg.dim, bias=False)
        self.w_k = nn.Linear(cfg.dim, cfg.dim, bias=False)

    def forward(self, batch: dict) -> torch.Tensor:
        h_hat, h_slots = self.trunk(batch)
        score = torch.einsum("bd,bkd->bk", self.w_q(h_hat), self.w_k(h_slots)) / math.sqrt(self.cfg.dim)
        logits = self.cfg.logit_clip * torch.tanh(score)
        return logits.masked_fill(~batch["slot_mask"], float("-inf"))


class SlotCritic(nn.Module):
    """Q(s, a) for every action slot: [B, K] (empty slots are masked by the caller)."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.trunk = GraphTrunk(cfg)
        self.head = nn.Sequential(nn.Linear(2 * cfg.dim, cfg.dim), nn.ReLU(), nn.Linear(cfg.dim, 1))

    def forward(self, batch: dict) -> torch.Tensor:
        h_hat, h_slots = self.trunk(batch)
        joint = torch.cat([h_hat[:, None].expand_as(h_slots), h_slots], dim=-1)
        return self.head(joint)[..., 0]


class TwinCritic(nn.Module):
    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.q1, self.q2 = SlotCritic(cfg), SlotCritic(cfg)

    def forward(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(batch), self.q2(batch)


def masked_distribution(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(probabilities, log-probabilities) with exact zeros on masked (-inf) slots."""
    logp = torch.log_softmax(logits, dim=-1)
    p = logp.exp()
    return p, torch.where(torch.isfinite(logp), logp, torch.zeros_like(logp))
