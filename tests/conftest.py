"""Shared test helpers: a trivial frontier-following planner and small maps."""

from collections import deque

import numpy as np
import pytest

from ir2swarm.belief import FREE
from ir2swarm.maps import GroundTruth


def corridor_world(width=60, height=21, start=(2, 8, 6, 13)) -> GroundTruth:
    """A walled strip with one inner wall (a door) so sensing, walls and links all matter."""
    free = np.zeros((height, width), dtype=bool)
    free[1:-1, 1:-1] = True
    free[1:-1, 30] = False
    free[9:12, 30] = True  # the door
    return GroundTruth(free, start, "strip")


def bfs_frontier_target(belief, position, hop=10):
    """Walk (4-connected, known free cells) toward the nearest frontier; the farthest path cell
    within `hop` that is reachable by a straight free segment is the next target."""
    grid, frontier = belief.grid, belief.frontier
    h, w = grid.shape
    start = (int(position[1]), int(position[0]))
    prev = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if frontier[cell]:
            path = [cell]
            while prev[path[-1]] is not None:
                path.append(prev[path[-1]])
            path = path[::-1]
            for k in range(min(hop, len(path) - 1), 0, -1):
                ty, tx = path[k]
                n = 2 * max(abs(ty - start[0]), abs(tx - start[1])) + 1
                ys = np.rint(np.linspace(start[0], ty, n)).astype(int)
                xs = np.rint(np.linspace(start[1], tx, n)).astype(int)
                if (grid[ys, xs] == FREE).all():
                    return (tx, ty)
            return (path[-1][1], path[-1][0])
        y, x = cell
        for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nxt = (y + dy, x + dx)
            if 0 <= nxt[0] < h and 0 <= nxt[1] < w and nxt not in prev and grid[nxt] == FREE:
                prev[nxt] = cell
                queue.append(nxt)
    return None


@pytest.fixture
def strip():
    return corridor_world()


@pytest.fixture(autouse=True, scope="session")
def _sigint_delivered_as_in_a_terminal():
    """A suite started in the background by a script (`cmd &`) inherits SIGINT ignored, and so would
    every process it starts: the Ctrl-C tests would then fail for a reason outside the code. A Python
    handler here is reset to the default on exec, so the children get Ctrl-C as from a terminal."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
