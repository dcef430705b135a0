"""Map loaders, writer, generators and the `maps` CLI."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy import ndimage

from ir2swarm.maps import (
    KINDS,
    GroundTruth,
    MapError,
    generate,
    load_map,
    load_map_folder,
    save_png,
)
from ir2swarm.maps import cli as maps_cli

SHARED = Path("/work/shared/maps/ir2-train")
SIZES = {"simple": (480, 640), "corridor": (480, 640), "hybrid": (500, 500),
         "complex": (1000, 1000)}
START_SIDE = {"simple": 16, "corridor": 16, "hybrid": 25, "complex": 25}


def _components(free: np.ndarray) -> int:
    return ndimage.label(free, structure=np.ones((3, 3)))[1]


def _tiny(start=(2, 2, 4, 4)) -> GroundTruth:
    free = np.zeros((10, 12), bool)
    free[1:9, 1:11] = True
    free[5, 1:8] = False
    return GroundTruth(free, start, name="tiny")


# --- generators ------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_generator_deterministic(kind):
    a, b, c = generate(kind, 7), generate(kind, 7), generate(kind, 8)
    assert np.array_equal(a.free, b.free) and a.start == b.start
    assert not np.array_equal(a.free, c.free)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_generator_valid(kind, seed):
    gt = generate(kind, seed)
    assert gt.shape == SIZES[kind]
    assert _components(gt.free) == 1
    x0, y0, x1, y1 = gt.start
    assert x1 - x0 == y1 - y0 == START_SIDE[kind]
    assert gt.free[y0:y1, x0:x1].all()
    border = np.concatenate([gt.free[0], gt.free[-1], gt.free[:, 0], gt.free[:, -1]])
    assert not border.any()
    assert 0.05 < gt.free.mean() < 0.6


def test_corridor_is_perfect_maze():
    # 9x7 maze cells + 62 passages, each a 32x32 block, as in every shared corridor map.
    assert generate("corridor", 3).free_count == 125 * 32 * 32


def test_generator_overrides():
    gt = generate("hybrid", 1, width=250, height=250)
    assert gt.shape == (250, 250) and _components(gt.free) == 1
    with pytest.raises(ValueError):
        generate("hybrid", 1, bogus=3)
    with pytest.raises(ValueError):
        generate("dungeon", 1)


# --- PNG -------------------------------------------------------------------------------------


def test_png_round_trip(tmp_path):
    for gt in (_tiny(), generate("hybrid", 4)):
        path = tmp_path / f"{gt.name}.png"
        save_png(gt, path)
        back = load_map(path)
        assert np.array_equal(back.free, gt.free) and back.start == gt.start
        assert back.name == gt.name and back.resolution == 1.0
        assert set(np.unique(cv2.imread(str(path), cv2.IMREAD_UNCHANGED))) == {127, 195, 208}


def test_png_without_start_block_gets_default(tmp_path):
    img = np.full((20, 20), 127, np.uint8)
    img[2:18, 2:18] = 195
    cv2.imwrite(str(tmp_path / "m.png"), img)
    gt = load_map(tmp_path / "m.png", name="custom")
    assert gt.name == "custom" and gt.free_count == 256
    x0, y0, x1, y1 = gt.start
    assert gt.free[y0:y1, x0:x1].all()


def test_rgba_png_start_block(tmp_path):
    # The simple set's RGBA colours: free (194,195,195), start (0,216,255) -> gray 203.
    img = np.zeros((40, 50, 4), np.uint8)
    img[:] = (127, 127, 127, 255)
    img[5:35, 5:45] = (194, 195, 195, 255)
    img[10:26, 20:36] = (0, 216, 255, 255)
    cv2.imwrite(str(tmp_path / "rgba.png"), img)
    gt = load_map(tmp_path / "rgba.png")
    assert gt.start == (20, 10, 36, 26) and gt.free_count == 30 * 40


@pytest.mark.parametrize(
    "kind,file", [("simple", "img_10.png"), ("corridor", "d_img_1001.png"), ("hybrid", "img_1.png"),
                  ("complex", "img_1002.png")]
)
def test_real_shared_map(kind, file):
    path = SHARED / kind / file
    if not path.is_file():
        pytest.skip("shared training maps not present")
    gt = load_map(path)
    assert gt.shape == SIZES[kind]
    x0, y0, x1, y1 = gt.start
    assert x1 - x0 == y1 - y0 == START_SIDE[kind]
    assert gt.free[y0:y1, x0:x1].all() and _components(gt.free) == 1


def test_load_map_folder_natural_sort(tmp_path):
    gt = _tiny()
    for i in (10, 2, 1):
        save_png(gt, tmp_path / f"img_{i}.png")
    (tmp_path / "notes.txt").write_text("not a map")
    assert [p.name for p in load_map_folder(tmp_path)] == ["img_1.png", "img_2.png", "img_10.png"]
    with pytest.raises(MapError, match="missing"):
        load_map_folder(tmp_path / "missing")


# --- ROS map_server --------------------------------------------------------------------------


def _ros(tmp_path, pixels, **meta):
    cv2.imwrite(str(tmp_path / "m.pgm"), np.asarray(pixels, np.uint8))
    keys = dict(image="m.pgm", resolution=0.05, origin=[0.0, 0.0, 0.0], negate=0,
                occupied_thresh=0.65, free_thresh=0.196)
    keys.update(meta)
    lines = [f"{k}: {v}" for k, v in keys.items() if v is not None]
    path = tmp_path / "m.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


ROS_PIXELS = [[0, 0, 0, 0], [0, 254, 254, 205], [0, 254, 254, 0], [0, 0, 0, 0]]  # 205 = unknown


def test_ros_yaml(tmp_path):
    gt = load_map(_ros(tmp_path, ROS_PIXELS))
    assert gt.resolution == 0.05 and gt.name == "m"
    expect = np.zeros((4, 4), bool)
    expect[1:3, 1:3] = True  # unknown (205) and occupied (0) are both undrivable
    assert np.array_equal(gt.free, expect)


def test_ros_yaml_negate_and_thresholds(tmp_path):
    neg = load_map(_ros(tmp_path, ROS_PIXELS, negate=1))
    assert np.array_equal(neg.free, np.asarray(ROS_PIXELS) == 0)
    # With free_thresh 0.3, the unknown grey (p = 50/255 = 0.196) counts as free.
    loose = load_map(_ros(tmp_path, ROS_PIXELS, free_thresh=0.3))
    assert loose.free[1, 3] and loose.free_count == 5


@pytest.mark.parametrize(
    "meta,needle",
    [
        (dict(resolution=None), "resolution"),
        (dict(resolution='"fast"'), "resolution"),
        (dict(resolution="true"), "resolution"),
        (dict(negate=2), "negate"),
        (dict(origin="[1, 2, 3, 4]"), "origin"),
        (dict(free_thresh=1.5), "free_thresh"),
        (dict(mode="weird"), "mode"),
        (dict(image="nope.pgm"), "nope.pgm"),
    ],
)
def test_ros_yaml_rejects_bad_keys(tmp_path, meta, needle):
    path = _ros(tmp_path, ROS_PIXELS, **meta)
    with pytest.raises(MapError, match=needle) as err:
        load_map(path)
    assert str(path) in str(err.value)


def test_ros_yaml_rejects_non_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(MapError, match="list.yaml"):
        load_map(path)
    path.write_text("image: [unclosed\n")
    with pytest.raises(MapError, match="YAML"):
        load_map(path)


def test_folder_skips_image_of_a_yaml(tmp_path):
    _ros(tmp_path, ROS_PIXELS, image="m.png")
    cv2.imwrite(str(tmp_path / "m.png"), np.asarray(ROS_PIXELS, np.uint8))
    assert [p.name for p in load_map_folder(tmp_path)] == ["m.yaml"]


# --- numpy -----------------------------------------------------------------------------------


def test_npy(tmp_path):
    gt = _tiny()
    np.save(tmp_path / "b.npy", gt.free)
    np.save(tmp_path / "i.npy", gt.free.astype(np.int64))
    paper = np.where(gt.free, 195, 127).astype(np.uint8)
    paper[2:4, 2:4] = 208
    np.save(tmp_path / "p.npy", paper)
    for f in ("b", "i", "p"):
        assert np.array_equal(load_map(tmp_path / f"{f}.npy").free, gt.free)
    assert load_map(tmp_path / "p.npy").start == (2, 2, 4, 4)
    np.save(tmp_path / "3d.npy", np.ones((3, 3, 3), bool))
    with pytest.raises(MapError, match="3d.npy"):
        load_map(tmp_path / "3d.npy")


# --- bad inputs ------------------------------------------------------------------------------


def _bad_files(tmp_path):
    good = tmp_path / "good.png"
    save_png(_tiny(), good)
    data = good.read_bytes()
    (tmp_path / "truncated.png").write_bytes(data[: len(data) // 2])
    (tmp_path / "text.png").write_text("hello, I am not an image\n")
    (tmp_path / "empty.png").write_bytes(b"")
    cv2.imwrite(str(tmp_path / "walls.png"), np.full((8, 8), 127, np.uint8))
    cv2.imwrite(str(tmp_path / "line.png"), np.full((1, 8), 195, np.uint8))
    (tmp_path / "garbage.npy").write_bytes(b"\x93NUMPY garbage")
    np.save(tmp_path / "walls.npy", np.zeros((5, 5), bool))
    (tmp_path / "map.bmp2").write_bytes(b"x")
    return ["truncated.png", "text.png", "empty.png", "walls.png", "line.png", "garbage.npy",
            "walls.npy", "map.bmp2", "missing.png"]


def test_loaders_reject_bad_files(tmp_path):
    for name in _bad_files(tmp_path):
        with pytest.raises(MapError) as err:
            load_map(tmp_path / name)
        assert name in str(err.value), str(err.value)


def test_specific_messages(tmp_path):
    _bad_files(tmp_path)
    for name, needle in [("truncated.png", "truncated"), ("text.png", "not a PNG"),
                         ("walls.png", "no free"), ("missing.png", "no such file"),
                         ("map.bmp2", "unknown map suffix")]:
        with pytest.raises(MapError, match=needle):
            load_map(tmp_path / name)


# --- CLI -------------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ir2swarm")
    maps_cli.register(parser.add_subparsers(dest="command"))
    return parser


def _run(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    return args.func(args)


def test_cli_generate_and_show(tmp_path, capsys):
    out = tmp_path / "set"
    assert _run(["maps", "generate", "--kind", "hybrid", "--count", "3", "--seed", "5",
                 "--out", str(out)]) == 0
    files = load_map_folder(out)
    assert [p.name for p in files] == ["img_1.png", "img_2.png", "img_3.png"]
    first = load_map(files[0])
    assert first.shape == (500, 500) and first.start[2] - first.start[0] == 25
    # Same seed, same set; maps within a set differ.
    again = tmp_path / "again"
    assert _run(["maps", "generate", "--kind", "hybrid", "--count", "1", "--seed", "5",
                 "--out", str(again)]) == 0
    assert (again / "img_1.png").read_bytes() == files[0].read_bytes()
    assert not np.array_equal(first.free, load_map(files[1]).free)

    preview = tmp_path / "preview.png"
    assert _run(["maps", "show", str(files[0]), "--out", str(preview)]) == 0
    img = cv2.imread(str(preview))
    assert img.shape == (500, 500, 3)
    x0, y0, _, _ = first.start
    assert tuple(img[y0, x0]) != tuple(img[0, 0])  # the start block stands out


def test_cli_show_bad_file(tmp_path, capsys):
    bad = tmp_path / "bad.png"
    bad.write_text("not a png")
    assert _run(["maps", "show", str(bad), "--out", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "bad.png" in err
    assert not (tmp_path / "p.png").exists()


def test_cli_maps_without_subcommand(capsys):
    assert _run(["maps"]) == 2
