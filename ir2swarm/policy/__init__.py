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


def average_models(paths: list[str | Path]) -> tuple[PolicyNet, dict]:
    """The uniform average of the weights of model files of one lineage (fine-tuned from one
    another, e.g. snapshots of a run and the model it started from): a "model soup" (Wortsman et
    al. 2022) or stochastic weight averaging (Izmailov et al. 2018). Averaging in one loss basin
    cancels part of each snapshot's own imitation error; it does not make sense across unrelated
    initialisations. Every file must have the same network config and the same observation
    (map_surplus on or off)."""
    if len(paths) < 2:
        raise ModelError("averaging needs at least two model files")
    models = [load_model(p) for p in paths]
    first_net, first_meta = models[0][0].cfg.to_dict(), models[0][1]
    for p, (net, meta) in zip(paths[1:], models[1:]):
        if net.cfg.to_dict() != first_net:
            raise ModelError(f"{p}: network {net.cfg.to_dict()} differs from {paths[0]}'s {first_net}")
        if meta.get("map_surplus", True) != first_meta.get("map_surplus", True):
            raise ModelError(f"{p}: map_surplus differs from {paths[0]}'s (the ablation reads other inputs)")
    states = [net.state_dict() for net, _ in models]
    avg = PolicyNet(models[0][0].cfg)
    avg.load_state_dict({k: torch.stack([s[k].float() for s in states]).mean(0).to(states[0][k].dtype)
                         for k in states[0]})
    avg.eval()
    keep = ("stage", "episodes", "updates", "wall_s", "code_version", "out")
    meta = {"network": first_meta.get("network"), "map_surplus": first_meta.get("map_surplus", True),
            "averaged_from": [dict({"file": str(p)}, **{k: m[k] for k in keep if k in m})
                              for p, (_net, m) in zip(paths, models)]}
    return avg, meta


__all__ = ["average_models", "GraphInput", "ModelError", "NetConfig", "PRESETS", "PolicyNet", "SlotCritic", "TwinCritic", "collate",
           "default_model_path", "from_observation", "load_model", "masked_distribution", "net_config", "save_model"]
