"""The IR2 policy: attention network (`network`), observation batching (`batch`) and model files.

A model file (`torch.save` of a dict) holds `format`, `net` (the NetConfig as a dict), `policy`
(the PolicyNet state dict) and `meta` (how it was trained: command, stage, episodes, updates,
code version). Training checkpoints carry more (critics, optimisers, replay, RNG) and are written
by `ir2swarm.train`; `export_model` strips one down to this.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from ir2swarm.policy.batch import GraphInput, collate, from_observation
from ir2swarm.policy.network import PRESETS, NetConfig, PolicyNet, SlotCritic, TwinCritic, masked_distribution, net_config

MODEL_FORMAT = 1
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_MODEL = REPO_ROOT / "models" / "ir2.pt"


class ModelError(ValueError):
    """A model file that is missing, unreadable or not an ir2swarm policy."""


def default_model_path() -> Path:
    """$IR2SWARM_MODEL, else models/ir2.pt of this checkout."""
    return Path(os.environ.get("IR2SWARM_MODEL", DEFAULT_MODEL))


def save_model(path: str | Path, policy: PolicyNet, meta: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()}
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": MODEL_FORMAT, "net": policy.cfg.to_dict(), "policy": state, "meta": dict(meta or {})}, tmp)
    os.replace(tmp, path)  # never leave a half-written model behind
    return path


_CACHE: dict[tuple[str, float], tuple[PolicyNet, dict]] = {}


def load_model(path: str | Path | None = None) -> tuple[PolicyNet, dict]:
    """(policy in eval mode, meta). Cached per process: every robot of an episode shares one copy."""
    p = Path(path) if path else default_model_path()
    try:
        key = (str(p.resolve()), p.stat().st_mtime)
    except OSError as exc:
        raise ModelError(f"{p}: no model file ({exc.strerror or exc}); train one with `ir2swarm train` "
                         "or pass --checkpoint FILE") from None
    if key in _CACHE:
        return _CACHE[key]
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a corrupt or foreign file
        raise ModelError(f"{p}: not a readable model file ({exc})") from None
    if not isinstance(data, dict) or "policy" not in data or "net" not in data:
        raise ModelError(f"{p}: not an ir2swarm model (needs 'net' and 'policy'; a training checkpoint? "
                         "use the models/ file or `ir2swarm train --export`)")
    policy = PolicyNet(net_config(data["net"]))
    try:
        policy.load_state_dict(data["policy"])
    except RuntimeError as exc:
        raise ModelError(f"{p}: weights do not match the network config ({exc})") from None
    policy.eval()
    _CACHE[key] = (policy, dict(data.get("meta", {})))
    return _CACHE[key]


__all__ = ["GraphInput", "ModelError", "NetConfig", "PRESETS", "PolicyNet", "SlotCritic", "TwinCritic", "collate",
           "default_model_path", "from_observation", "load_model", "masked_distribution", "net_config", "save_model"]
