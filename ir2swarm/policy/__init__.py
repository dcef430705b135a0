"""The IR2 policy: attention network (`network`), observation batching (`batch`) and model files.

A model file (`torch.save` of a dict) holds `format`, `net` (the NetConfig as a dict), `policy`
(the PolicyNet state dict) and `meta` (how it was trained: command, stage, episodes, updates,
code version). An ensemble's file holds `ensemble` instead of `net` and `policy`: a list of
{`net`, `policy`}, one per member (`ensemble_models`). Training checkpoints carry more (critics,
optimisers, replay, RNG) and are written by `ir2swarm.train`; `export_model` strips one down to this.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from ir2swarm.policy.batch import GraphInput, collate, from_observation
from ir2swarm.policy.ensemble import EnsemblePolicy
from ir2swarm.policy.network import PRESETS, NetConfig, PolicyNet, SlotCritic, TwinCritic, masked_distribution, net_config

MODEL_FORMAT = 1
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_MODEL = REPO_ROOT / "models" / "ir2.pt"


class ModelError(ValueError):
    """A model file that is missing, unreadable or not an ir2swarm policy."""


def default_model_path() -> Path:
    """$IR2SWARM_MODEL, else models/ir2.pt of this checkout."""
    return Path(os.environ.get("IR2SWARM_MODEL", DEFAULT_MODEL))


def _weights(policy: PolicyNet) -> dict:
    return {"net": policy.cfg.to_dict(),
            "policy": {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()}}


def save_model(path: str | Path, policy: PolicyNet | EnsemblePolicy, meta: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(policy, EnsemblePolicy):
        body = {"ensemble": [_weights(m) for m in policy.members]}
    else:
        body = _weights(policy)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": MODEL_FORMAT, **body, "meta": dict(meta or {})}, tmp)
    os.replace(tmp, path)  # never leave a half-written model behind
    return path


_CACHE: dict[tuple[str, float], tuple[PolicyNet | EnsemblePolicy, dict]] = {}


def load_model(path: str | Path | None = None) -> tuple[PolicyNet | EnsemblePolicy, dict]:
    """(policy in eval mode, meta). Cached per process: every robot of an episode shares one copy.
    An ensemble file gives an EnsemblePolicy (inference only: training refuses it)."""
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
    if isinstance(data, dict) and "ensemble" in data:
        members = data["ensemble"]
        if not isinstance(members, list) or len(members) < 2:
            raise ModelError(f"{p}: an ensemble file needs a list of at least two members")
        policy = EnsemblePolicy([_policy_from(p, m, f"member {i}") for i, m in enumerate(members)])
    else:
        policy = _policy_from(p, data)
    policy.eval()
    _CACHE[key] = (policy, dict(data.get("meta", {})))
    return _CACHE[key]


def _policy_from(p: Path, data, what: str = "") -> PolicyNet:
    where = f"{p} ({what})" if what else str(p)
    if not isinstance(data, dict) or "policy" not in data or "net" not in data:
        raise ModelError(f"{where}: not an ir2swarm model (needs 'net' and 'policy'; a training checkpoint? "
                         "use the models/ file or `ir2swarm train --export`)")
    try:
        policy = PolicyNet(net_config(data["net"]))
        policy.load_state_dict(data["policy"])
    except (RuntimeError, TypeError, ValueError, KeyError) as exc:
        raise ModelError(f"{where}: weights do not match the network config ({exc})") from None
    return policy


def ensemble_models(paths: list[str | Path]) -> tuple[EnsemblePolicy, dict]:
    """An ensemble of model files (`EnsemblePolicy`: the mean of their action distributions).
    Members may differ in inputs and lineage, not in the observation they were trained on
    (map_surplus on or off); an ensemble file cannot itself be a member."""
    if len(paths) < 2:
        raise ModelError("an ensemble needs at least two model files")
    models = [load_model(p) for p in paths]
    surplus = models[0][1].get("map_surplus", True)
    for p, (net, meta) in zip(paths, models):
        if isinstance(net, EnsemblePolicy):
            raise ModelError(f"{p}: is an ensemble already; list its members instead")
        if meta.get("map_surplus", True) != surplus:
            raise ModelError(f"{p}: map_surplus differs from {paths[0]}'s (the ablation reads other inputs)")
    members = []
    for net, _ in models:  # copies: the cached member stays as loaded
        copy = PolicyNet(net.cfg)
        copy.load_state_dict(net.state_dict())
        members.append(copy)
    keep = ("stage", "episodes", "updates", "wall_s", "code_version", "out", "network")
    meta = {"network": "ensemble", "map_surplus": surplus,
            "ensemble_of": [dict({"file": str(p)}, **{k: m[k] for k in keep if k in m})
                            for p, (_net, m) in zip(paths, models)]}
    ens = EnsemblePolicy(members)
    ens.eval()
    return ens, meta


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
    for p, (net, _meta) in zip(paths, models):
        if isinstance(net, EnsemblePolicy):
            raise ModelError(f"{p}: an ensemble cannot be weight-averaged")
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


__all__ = ["average_models", "ensemble_models", "EnsemblePolicy", "GraphInput", "ModelError", "NetConfig", "PRESETS", "PolicyNet", "SlotCritic", "TwinCritic", "collate",
           "default_model_path", "from_observation", "load_model", "masked_distribution", "net_config", "save_model"]
