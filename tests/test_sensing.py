import numpy as np
import pytest

from ir2swarm.sensing import Lidar, ray_tree, reference_visible


def seen_mask(free, pos, r):
    rows, cols, _ = Lidar(free, r).scan(pos)
    mask = np.zeros_like(free)
    mask[rows, cols] = True
    return mask


def blocky_map(rng, size=70, blocks=25):
    free = np.ones((size, size), dtype=bool)
    for _ in range(blocks):
        x, y = rng.integers(0, size, 2)
        w, h = rng.integers(1, 6, 2)
        free[y : y + h, x : x + w] = False
    return free


@pytest.mark.parametrize("seed", range(6))
def test_lidar_matches_brute_force_reference(seed):
    rng = np.random.default_rng(seed)
    free = blocky_map(rng) if seed % 2 else rng.random((70, 70)) > 0.08
    pos = (int(rng.integers(5, 65)), int(rng.integers(5, 65)))
    free[pos[1], pos[0]] = True
    assert np.array_equal(seen_mask(free, pos, 25), reference_visible(free, pos, 25))


def test_open_space_every_cell_in_range_is_seen():
    free = np.ones((201, 201), dtype=bool)
    mask = seen_mask(free, (100, 100), 80)
    ys, xs = np.mgrid[:201, :201]
    disc = (xs - 100) ** 2 + (ys - 100) ** 2 <= 80**2
    assert np.array_equal(mask, disc)  # no gaps near the rim, nothing outside range


def test_nothing_behind_a_wall_is_seen_and_the_wall_face_is():
    free = np.ones((120, 120), dtype=bool)
    free[:, 70:72] = False  # a 2-cell wall across the map
    rows, cols, occ = Lidar(free, 60).scan((40, 60))
    assert cols.max() <= 71
    seen_wall = cols[occ]
    assert set(np.unique(seen_wall)) >= {70}
    # every face cell of the wall within range is seen (no unknown seams along it)
    face_rows = rows[occ & (cols == 70)]
    in_range = [y for y in range(120) if (70 - 40) ** 2 + (y - 60) ** 2 <= 60**2]
    assert set(face_rows.tolist()) == set(in_range)


def test_rays_stay_close_to_the_straight_segment():
    tree = ray_tree(80)
    assert tree.max_deviation < 2.0
    rng = np.random.default_rng(0)
    for i in rng.integers(1, len(tree), 200):
        tx, ty = int(tree.dx[i]), int(tree.dy[i])
        length = np.hypot(tx, ty)
        for cx, cy in tree.ray(int(i)):
            assert abs(cx * ty - cy * tx) / length <= tree.max_deviation + 1e-9
        assert tree.ray(int(i))[-1] == (tx, ty)


def test_scan_at_map_edge_stays_inside_and_rejects_outside():
    free = np.ones((30, 40), dtype=bool)
    rows, cols, _ = Lidar(free, 20).scan((0, 0))
    assert rows.min() >= 0 and cols.min() >= 0 and rows.max() < 30 and cols.max() < 40
    with pytest.raises(ValueError, match="outside"):
        Lidar(free, 20).scan((40, 0))
