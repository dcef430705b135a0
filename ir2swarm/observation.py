"""The one observation builder used by training, evaluation and the runtime (paper, "Observation Space").

Each node of the combined graph carries six features, in the order of FEATURES:
  x, y          position times coord_scale
  utility       visible frontier points times utility_scale
  guidepost     visits: log2(1 + n) for a node this robot made n decisions standing on, capped at
                guidepost_cap (n = 1 gives 1, the paper's binary "visited", so a bare set of
                ids reads as before; the log keeps a robot waiting at a rendezvous for 50 steps
                from outweighing every other feature, and still tells a node passed once from a
                node the robot keeps coming back to)
  position      -1 on the own robot's node, +1 on the node at a teammate's believed cell (the
                graph holds one there, see HierarchicalGraph; else the nearest node), else 0
  map_surplus   s_j: along the graph's shortest path from the robot to each teammate k whose map
                deficit dM = own_explored - teammate_explored is at least dM_min,
                s_j = d_j (dM' - s_min) / d_k + s_min  (dM' = dM * surplus_scale; d_j the distance
                along the path, d_k its length), the maximum over overlapping paths, 0 elsewhere.
Three coordination features beyond the paper's five (session 8; the paper's robots share poses
only, ours also share where they head, as every baseline here shares its goal). The heading is
`intent["heading"]`, set by `ir2swarm.planners.ir2.heading` from the move actually made, in
training (whoever drove) as at evaluation and in the runtime, so the features mean the same
everywhere:
  goal_lower    1 on nodes within claim_radius of the heading shared by a teammate with a lower id
                (heard at most claim_max_age steps ago), else 0
  goal_higher   the same for teammates with a higher id (lower ids choose first in the baselines'
                allocation, so the two are kept apart)
  own_goal      1 on the node at this robot's heading of its previous decision, else 0
  claim_lower   graded goal_lower (session 18): max(0, 1 - d / (2 claim_radius)), d the distance to
                the nearest lower-id teammate's heading. goal_lower reads 1 on every slot of a robot
                right behind that teammate (the heading is a node or two ahead, the disc covers the
                neighbourhood); this still tells the slots apart. Last, so models that read the
                first 11 inputs see what they were trained on.
Two team inputs (sessions 22, 23), computed only for a model that reads them (the planner passes
`linked`, the teammates in contact now; without it both are 0):
  allocated     1 on the graph path to the viewpoint pursuit's greedy allocation gives this robot
                (`ir2swarm.allocation.allocated_path`)
  near_team     exp(-max(0, d - near_radius) / near_length), d the distance to the nearest
                teammate this robot knows where it is: a linked one, or one heard at most
                near_max_age steps ago (where it was heard); 1 with none. The factor pursuit's
                cohesion term (`cohesion_radius`) gives viewpoints, so a student of that teacher
                reads what it weighs.
Without the coordination features robots in contact see the same graph and herd (corridor success 30 %, connected
0.68, models/HISTORY.md, "Session 8").
Sources of the defaults: authors = marmotlab/IR2-Multi-Robot-RL-Exploration parameter.py.

Which teammates to pass: the planner's view (`GraphPlanner.believed`), where a believed pose the
robot's own sensing contradicts is already dropped (see `contradicted_teammates`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from ir2swarm.allocation import allocated_path
from ir2swarm.graph.combined import CombinedGraph, walk
from ir2swarm.graph.los import segments_clear

FEATURES = ("x", "y", "utility", "guidepost", "position", "map_surplus", "goal_lower", "goal_higher", "own_goal",
            "claim_lower", "allocated", "near_team")


@dataclass(frozen=True)
class ObservationParams:
    coord_scale: float | None = None
    """None = 1 / max(H, W). Authors: NODE_COORDS_SCALING_FACTOR = 1/1000 (complex), 1/640 (easy)."""
    utility_scale: float = 1 / 50
    """Authors: NODE_UTILITY_SCALING_FACTOR (their frontier points are pooled by 4, as ours by default)."""
    surplus_min_value: float = 0.1
    """s_min. Authors: MAP_DELTA_MIN_CONST."""
    guidepost_cap: float = 3.0
    """Largest guidepost value: log2(1 + 7), reached after 7 decisions on one node."""
    surplus_min_delta: float | None = None
    """dM_min in cells; None = 1 % of the map area H*W. Authors: MIN_MAP_DELTA_MAP_RATIO=0.01 times the map area."""
    surplus_scale: float | None = None
    """dM' = dM * surplus_scale; None = 8 / (H*W). Authors: MAP_DELTA_NORM_FACTOR / map area."""
    claim_radius: float = 60.0
    """Cells around a teammate's shared goal marked goal_lower / goal_higher (nearest's claim_radius)."""
    claim_max_age: int = 40
    """Steps after which a teammate's shared goal is ignored (nearest's claim_max_age)."""
    # the `allocated` input (ir2swarm.allocation.allocated_path): pursuit's allocation figures
    alloc_cost_offset: float = 10.0
    alloc_radius: float = 60.0
    alloc_discount: float = 0.1
    alloc_goal_bonus: float = 1.5
    alloc_seed_radius: float = 40.0
    alloc_claim_discount: float = 0.2
    alloc_claim_max_age: int = 30
    alloc_rival_discount: float = 0.3
    alloc_rival_margin: float = 20.0
    alloc_alone: bool = False
    """Whether a robot with no teammate in contact reads `allocated` too (its own best viewpoint,
    claims of absent teammates discounted). Trained so (stage 2-alloc, session 22) the policy
    matched pursuit with every map shared but finished the union of the maps later than without
    the input under the paper's comms (79 against 74 steps, 30 hybrid maps): a lone robot's
    allocation knows too little of its teammates, so it is left 0 then."""
    # the `near_team` input: pursuit's cohesion figures (cohesion_radius / _length, claim_max_age)
    near_radius: float = 120.0
    near_length: float = 120.0
    near_max_age: int = 30

    def min_delta_cells(self, area: float) -> float:
        """dM_min in cells for a map of `area` cells: how far behind a teammate's map must be to be owed."""
        return self.surplus_min_delta if self.surplus_min_delta is not None else 0.01 * area


@dataclass
class Observation:
    node_ids: np.ndarray  # int64 [N], flat cell ids (stable across steps and robots)
    node_xy: np.ndarray  # int64 [N, 2]
    features: np.ndarray  # float32 [N, len(FEATURES)]
    adjacency: np.ndarray  # bool [N, N], True = edge; the diagonal is True (a node neighbours itself)
    current_index: int
    neighbor_indices: np.ndarray  # int64 [k]: the action set, current node first, padded with -1
    neighbor_mask: np.ndarray  # bool [k], True where neighbor_indices is a real node


def build_observation(graph: Any, robot_xy, teammates: Mapping[int, Any], own_explored_cells: int,
                      visited: Iterable[int] | np.ndarray | Mapping[int, int], params: ObservationParams | None = None,
                      map_surplus: bool = True, robot_id: int | None = None, step: int | None = None,
                      own_goal=None, linked: Iterable[int] | None = None) -> Observation:
    """Observation of one robot from its graph (a HierarchicalGraph or a CombinedGraph).

    teammates: id -> object with `.position` ((x, y) or None when unknown) and `.explored_cells`
    (int or None). visited: node ids (y * W + x) this robot has visited (each counts once), or a
    mapping node id -> visit count (`GraphPlanner.visits`). map_surplus=False is the ablation:
    that feature is all zeros. The goal features read `.intent["heading"]` and `.step` of each
    teammate record; they need robot_id and step (the decision's), and own_goal ((x, y) or None) is
    this robot's heading at its previous decision. linked: the teammates in contact now (the
    `allocated` input; None leaves it 0).
    """
    p = params or ObservationParams()
    g: CombinedGraph = graph.combined if hasattr(graph, "combined") else graph
    area = float(g.shape[0] * g.shape[1])
    n = len(g)
    if n == 0:
        raise ValueError("the graph has no node yet: update it with a belief first")
    current = g.nearest(robot_xy)

    feats = np.zeros((n, len(FEATURES)), dtype=np.float32)
    feats[:, 0:2] = g.xy * (p.coord_scale if p.coord_scale is not None else 1.0 / max(g.shape))
    feats[:, 2] = g.utility * p.utility_scale
    feats[:, 3] = guidepost(g.ids, visited, p.guidepost_cap)
    known = {k: t for k, t in teammates.items() if getattr(t, "position", None) is not None}
    for t in known.values():
        feats[node_at(g, t.position), 4] = 1.0
    feats[current, 4] = -1.0
    if map_surplus:
        feats[:, 5] = surplus_utility(g, current, known, own_explored_cells, p, area)
    if robot_id is not None and step is not None:
        lower, higher = teammate_goals(teammates, robot_id, step, p.claim_max_age)
        feats[:, 6] = near_any(g.xy, lower, p.claim_radius)
        feats[:, 7] = near_any(g.xy, higher, p.claim_radius)
        feats[:, 9] = graded_nearness(g.xy, lower, 2.0 * p.claim_radius)
    if own_goal is not None:
        feats[node_at(g, own_goal), 8] = 1.0
    linked = list(linked) if linked is not None else None
    if linked is not None and robot_id is not None and step is not None and (p.alloc_alone or linked):
        ids = np.fromiter(visited.keys(), np.int64) if isinstance(visited, Mapping) else np.asarray(list(visited), np.int64)
        feats[:, 10] = allocated_path(g, current, teammates, linked, robot_id, own_goal, step, ids, p)
    if linked is not None and step is not None:
        anchors = [t.position for k, t in known.items() if k in linked or step - int(getattr(t, "step", step)) <= p.near_max_age]
        feats[:, 11] = cohesion_factor(g.xy, anchors, p.near_radius, p.near_length)

    adjacency = np.zeros((n, n), dtype=bool)
    rows = np.repeat(np.arange(n), np.diff(g.adjacency.indptr))
    adjacency[rows, g.adjacency.indices] = True
    adjacency[np.arange(n), np.arange(n)] = True
    actions = g.neighbors(current)
    neighbor_indices = np.full(g.k, -1, dtype=np.int64)
    neighbor_indices[: len(actions)] = actions
    return Observation(g.ids, g.xy, feats, adjacency, current, neighbor_indices, neighbor_indices >= 0)


def cohesion_factor(xy: np.ndarray, anchors: list, radius: float, length: float) -> np.ndarray:
    """float64 [N]: exp(-max(0, d - radius) / length), d a point's distance to the nearest anchor
    (teammate position); 1 everywhere with no anchor (nobody to stay near). Pursuit's cohesion
    weight of its viewpoints and, at the graph's nodes, the `near_team` input."""
    if not anchors:
        return np.ones(len(xy))
    d = np.sqrt(nearest_sq_distance(xy, np.asarray([a[:2] for a in anchors], dtype=float)))
    return np.exp(-np.maximum(0.0, d - radius) / length)


def guidepost(ids: np.ndarray, visited, cap: float) -> np.ndarray:
    """log2(1 + visits) per node id, at most cap (see the module docstring)."""
    if isinstance(visited, Mapping):
        keys = np.fromiter(visited.keys(), dtype=np.int64, count=len(visited))
        counts = np.fromiter(visited.values(), dtype=np.float64, count=len(visited))
    else:
        keys = np.unique(np.asarray(visited if isinstance(visited, np.ndarray) else list(visited), dtype=np.int64))
        counts = np.ones(len(keys))
    out = np.zeros(len(ids), dtype=np.float32)
    if len(keys) == 0:
        return out
    order = np.argsort(keys)
    keys, counts = keys[order], counts[order]
    i = np.minimum(np.searchsorted(keys, ids), len(keys) - 1)
    hit = keys[i] == ids
    out[hit] = np.minimum(np.log2(1.0 + np.maximum(counts[i[hit]], 0.0)), cap)
    return out


def teammate_goals(teammates: Mapping[int, Any], robot_id: int, step: int, max_age: int) -> tuple[np.ndarray, np.ndarray]:
    """Headings ([M, 2] float) shared by lower-id and by higher-id teammates, heard <= max_age ago."""
    lower, higher = [], []
    for k, t in teammates.items():
        intent = getattr(t, "intent", None) or {}
        goal = intent.get("heading") if isinstance(intent, Mapping) else None
        if goal is None or step - int(getattr(t, "step", step)) > max_age:
            continue
        (lower if k < robot_id else higher).append(goal[:2])
    as_array = lambda a: np.asarray(a, dtype=float).reshape(-1, 2)  # noqa: E731
    return as_array(lower), as_array(higher)


def nearest_sq_distance(xy: np.ndarray, points: np.ndarray) -> np.ndarray:
    """[N]: squared distance from each node to the nearest of `points` (inf with none)."""
    if len(points) == 0:
        return np.full(len(xy), np.inf)
    return ((xy[:, None, :].astype(float) - points[None]) ** 2).sum(-1).min(1)


def near_any(xy: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """float32 [N]: 1 where a node lies within radius of any point."""
    return (nearest_sq_distance(xy, points) <= radius * radius).astype(np.float32)


def graded_nearness(xy: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """float32 [N]: max(0, 1 - d / radius), d a node's distance to the nearest point (0 with none)."""
    d = np.sqrt(nearest_sq_distance(xy, points))
    return np.clip(1.0 - d / radius, 0.0, None).astype(np.float32)


def node_at(g: CombinedGraph, xy) -> int:
    """The node on cell xy, else the nearest node."""
    i = int(g.index_of(int(xy[1]) * g.width + int(xy[0])))
    return i if i >= 0 else g.nearest(xy)


def contradicted_teammates(free: np.ndarray, robot_xy, positions: Mapping[int, Any], connected: Iterable[int],
                           sensor_range: float | None) -> tuple[set[int], set[int]]:
    """Believed teammate poses the robot's own knowledge rules out, as (seen_empty, off_map):

    - seen_empty: the believed cell lies within sensor_range of the robot and in line of sight
      over known-free cells (the graph's LOS rule), so the robot is sensing it now, and the
      teammate is not linked. A teammate in plain view would be seen (a lidar returns a robot)
      and, under the paper's signal model, linked (the -70 dBm threshold reaches ~310 cells in
      line of sight, far past the 80-cell lidar), so it is not there any more. This stays true
      after the robot moves on: the caller forgets the pose until a newer record arrives.
    - off_map: the believed cell is not free in the robot's belief. Every record names a cell its
      sender stood on, and the sender's map arrives with it, so this is only a transient (a map
      delta lagging the record, or a corrupt one); no graph node can stand there, so it is left
      out for this decision only.
    Linked teammates (`connected`) are never dropped: their poses are exact. free: bool [H, W],
    the belief's known-free cells; sensor_range None (unknown) skips the first rule. Pure: no
    state; positions id -> (x, y) or None.
    """
    linked = set(connected)
    h, w = free.shape
    seen, off = set(), set()
    ks, cells = [], []
    for k, xy in positions.items():
        if xy is None or k in linked:
            continue
        x, y = int(xy[0]), int(xy[1])
        if not (0 <= x < w and 0 <= y < h) or not free[y, x]:
            off.add(k)
        else:
            ks.append(k)
            cells.append((x, y))
    if sensor_range is not None and ks:
        b = np.asarray(cells, dtype=np.int64)
        a = np.repeat(np.asarray(robot_xy, dtype=np.int64)[None, :2], len(b), axis=0)
        near = np.hypot(*(b - a).T) <= sensor_range
        clear = np.zeros(len(b), dtype=bool)
        if near.any():
            clear[near] = segments_clear(free, a[near], b[near])
        seen = {k for k, c in zip(ks, clear.tolist()) if c}
    return seen, off


def surplus_utility(g: CombinedGraph, current: int, teammates: Mapping[int, Any], own_explored_cells: int,
                    p: ObservationParams, area: float) -> np.ndarray:
    """Map-surplus utility s per node (the paper's equation; see the module docstring)."""
    s = np.zeros(len(g), dtype=np.float32)
    min_delta = p.min_delta_cells(area)
    scale = p.surplus_scale if p.surplus_scale is not None else 8.0 / area
    s_min = p.surplus_min_value
    owed = []
    for t in teammates.values():
        explored = getattr(t, "explored_cells", None)
        if explored is not None and own_explored_cells - explored >= min_delta:
            owed.append((node_at(g, t.position), (own_explored_cells - explored) * scale))
    if not owed:
        return s
    dist, pred = g.dijkstra(current)
    for target, delta in owed:
        path = walk(pred, current, target)
        if not path:
            continue  # teammate not reachable on our graph
        d_k = dist[target]
        d_j = dist[path]
        values = d_j * (delta - s_min) / d_k + s_min if d_k > 0 else np.full(len(path), s_min)
        np.maximum.at(s, path, values.astype(np.float32))
    return s
