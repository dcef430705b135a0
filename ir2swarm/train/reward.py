"""The IR2 reward (paper, "Reward Structure"), coefficients from the config.

Per robot and decision:
  r = frontier_removed / frontier_div       r_f: points of the privileged merged-map frontier that
                                             went away this step within this robot's sensor range
    + utility / utility_div                 r_o: visible frontier points of the chosen node
    + surplus_weight * s                    r_s: map-surplus value at the chosen node (0 in the ablation)
    - travelled / distance_div              r_d: path driven this step (cells)
    + completion                            r_c: to every robot when the whole task completes
Defaults are the authors' coded figures (25, 50, 1, 512, 40). The merged map is privileged: it is
used for the reward only, never shown to a robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ir2swarm.belief import merged_frontier


@dataclass
class RewardConfig:
    frontier_div: float = 25.0
    utility_div: float = 50.0
    surplus_weight: float = 1.0
    distance_div: float = 512.0
    completion: float = 40.0


def pooled_frontier(grids: list[np.ndarray], pool: int) -> np.ndarray:
    """Frontier of the merged grids, one point per pool x pool block: bool [ceil(H/p), ceil(W/p)]."""
    f = merged_frontier(grids)
    h, w = f.shape
    ph, pw = -(-h // pool), -(-w // pool)
    padded = np.zeros((ph * pool, pw * pool), dtype=bool)
    padded[:h, :w] = f
    return padded.reshape(ph, pool, pw, pool).any(axis=(1, 3))


def frontier_removed(before: np.ndarray, after: np.ndarray, positions: np.ndarray, pool: int,
                     sensor_range: float) -> np.ndarray:
    """Per robot: merged-frontier points gone this step within sensor range of its new position."""
    by, bx = np.nonzero(before & ~after)
    if len(by) == 0:
        return np.zeros(len(positions))
    centres = np.stack([bx, by], axis=1) * pool + (pool - 1) / 2.0
    d2 = ((centres[None] - np.asarray(positions, float)[:, None]) ** 2).sum(-1)
    return (d2 <= sensor_range**2).sum(1).astype(float)


def step_rewards(cfg: RewardConfig, removed: np.ndarray, utility_feature: np.ndarray, surplus: np.ndarray,
                 travelled: np.ndarray, done: bool, utility_scale: float) -> np.ndarray:
    """Vector of per-robot rewards. utility_feature is the observation's utility (points * utility_scale)."""
    utility_points = np.asarray(utility_feature, float) / utility_scale
    r = (np.asarray(removed, float) / cfg.frontier_div + utility_points / cfg.utility_div
         + cfg.surplus_weight * np.asarray(surplus, float) - np.asarray(travelled, float) / cfg.distance_div)
    return r + (cfg.completion if done else 0.0)
