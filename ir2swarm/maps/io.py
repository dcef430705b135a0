"""Map file loaders and the paper's PNG writer: the only place map files are parsed.

Every bad input becomes a MapError naming the file, so callers never see a cv2 None,
a numpy error or a YAML traceback.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import cv2
import numpy as np
import yaml

from ir2swarm.maps.types import GroundTruth, MapError, default_start_block

# The paper's encoding (after 8-bit grayscale conversion).
OBSTACLE, FREE, START = 127, 195, 208
FREE_ABOVE = 150  # gray values > 150 are drivable
MAX_START_SIDE = 64  # a start block is "small"; larger regions of a second value are not one
SUFFIXES = (".png", ".yaml", ".yml", ".npy")
_PNG_SIG = b"\x89PNG\r\n\x1a\n"
_ROS_MODES = ("trinary", "scale", "raw")


def load_map(path: str | Path, *, name: str | None = None) -> GroundTruth:
    """Load a ground-truth map from .png (paper encoding), ROS map_server .yaml, or .npy."""
    p = Path(path)
    loader = {".png": _load_png, ".yaml": _load_yaml, ".yml": _load_yaml, ".npy": _load_npy}.get(
        p.suffix.lower()
    )
    if loader is None:
        raise MapError(f"{p}: unknown map suffix {p.suffix!r} (expected {', '.join(SUFFIXES)})")
    if not p.is_file():
        raise MapError(f"{p}: no such file")
    try:
        free, start, resolution = loader(p)
        return GroundTruth(free, start, name=name or p.stem, resolution=resolution)
    # Inner helpers raise path-less messages; the path is added once, here.
    except MapError as e:
        raise MapError(f"{p}: {e}") from None
    except (OSError, ValueError, TypeError, EOFError, cv2.error) as e:
        raise MapError(f"{p}: cannot read map: {e}") from None


def save_png(gt: GroundTruth, path: str | Path) -> None:
    """Write gt in the paper encoding: 127 obstacle, 195 free, 208 free cells of the start box."""
    p = Path(path)
    if p.suffix.lower() != ".png":
        raise MapError(f"{p}: save_png writes .png files only")
    gray = np.where(gt.free, FREE, OBSTACLE).astype(np.uint8)
    x0, y0, x1, y1 = gt.start
    box = gray[y0:y1, x0:x1]
    box[gt.free[y0:y1, x0:x1]] = START  # obstacle cells keep 127 so free space round-trips exactly
    ok, buf = cv2.imencode(".png", gray)
    if not ok:
        raise MapError(f"{p}: PNG encoding failed")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(buf.tobytes())


def load_map_folder(directory: str | Path) -> list[Path]:
    """Map files in a folder, naturally sorted (img_2 before img_10).

    Images referenced by a ROS yaml in the same folder are part of that map, not maps themselves.
    """
    d = Path(directory)
    if not d.is_dir():
        raise MapError(f"{d}: not a directory")
    files = [f for f in d.iterdir() if f.is_file() and f.suffix.lower() in SUFFIXES]
    referenced = set()
    for f in files:
        if f.suffix.lower() in (".yaml", ".yml"):
            try:
                meta = yaml.safe_load(f.read_text())
            except (OSError, UnicodeDecodeError, yaml.YAMLError):
                continue  # load_map reports it properly later
            if isinstance(meta, dict) and isinstance(meta.get("image"), str):
                referenced.add((d / meta["image"]).resolve())
    files = [f for f in files if f.resolve() not in referenced]
    if not files:
        raise MapError(f"{d}: no map files ({', '.join(SUFFIXES)})")
    return sorted(files, key=_natural_key)


def _natural_key(p: Path) -> tuple:
    # re.split with a group puts digit runs at odd indices, so element types line up across names.
    parts = re.split(r"(\d+)", p.name.lower())
    return tuple(int(t) if i % 2 else t for i, t in enumerate(parts)), p.name


# --- images ----------------------------------------------------------------------------------


def _read_image(p: Path) -> np.ndarray:
    """Decode an image file as uint8, 2-D or with 3/4 channels, with explicit failure reasons."""
    data = p.read_bytes()
    if not data:
        raise MapError("empty file")
    if p.suffix.lower() == ".png":
        if not data.startswith(_PNG_SIG):
            raise MapError("not a PNG file (bad signature)")
        # libpng may half-decode a cut file; a missing IEND chunk is the unambiguous sign.
        if b"IEND" not in data[-64:]:
            raise MapError("truncated PNG (no IEND chunk)")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise MapError("cannot decode image (corrupt or unsupported format)")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise MapError(f"unsupported pixel type {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] in (3, 4))):
        raise MapError(f"unsupported image layout {img.shape}")
    if min(img.shape[:2]) < 2:
        raise MapError(f"image is {img.shape[1]}x{img.shape[0]}; a map needs at least 2x2 pixels")
    return img


def _to_gray(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        return img
    code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
    return cv2.cvtColor(img, code)


def _decode_paper(gray: np.ndarray) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """Paper encoding: > 150 free; a second free value forming a small square is the start block."""
    free = gray > FREE_ABOVE
    if not free.any():
        raise MapError(f"map has no free cell (no pixel value > {FREE_ABOVE})")
    values, counts = np.unique(gray[free], return_counts=True)
    order = np.argsort(-counts, kind="stable")
    for v in values[order[1:9]]:  # the most common is plain free space; a few runners-up suffice
        ys, xs = np.nonzero(gray == v)
        x0, y0, x1, y1 = int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1
        w, h = x1 - x0, y1 - y0
        if max(w, h) <= MAX_START_SIDE and max(w, h) <= 2 * min(w, h) and 2 * len(xs) >= w * h:
            return free, (x0, y0, x1, y1)
    return free, default_start_block(free)


def _load_png(p: Path):
    free, start = _decode_paper(_to_gray(_read_image(p)))
    return free, start, 1.0


# --- numpy -----------------------------------------------------------------------------------


def _load_npy(p: Path):
    a = np.load(p, allow_pickle=False)
    if not isinstance(a, np.ndarray) or a.ndim != 2:
        raise MapError(f"expected a 2-D array, got shape {getattr(a, 'shape', None)}")
    if min(a.shape) < 2:
        raise MapError(f"array shape {a.shape}; a map needs at least 2x2 cells")
    if a.dtype == bool:
        free = a
    elif a.dtype.kind in "iuf" and np.isin(a, (0, 1)).all():
        free = a == 1  # 1 = free, matching the bool convention
    elif a.dtype == np.uint8:
        free, start = _decode_paper(a)
        return free, start, 1.0
    else:
        raise MapError(f"array must be bool, 0/1 or paper-encoded uint8, got {a.dtype}")
    if not free.any():
        raise MapError("map has no free cell")
    return free, default_start_block(free), 1.0


# --- ROS map_server --------------------------------------------------------------------------


def _number(meta: dict, key: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    v = meta[key]
    # bool is an int subclass; "resolution: true" is a typo, not 1.0.
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MapError(f"key {key!r} must be a number, got {v!r}")
    if not lo <= v <= hi:
        raise MapError(f"key {key!r} = {v} outside [{lo}, {hi}]")
    return float(v)


def _load_yaml(p: Path):
    try:
        meta = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise MapError(f"invalid YAML: {e}") from None
    if not isinstance(meta, dict):
        raise MapError("expected a mapping with map_server keys")
    required = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
    missing = [k for k in required if k not in meta]
    if missing:
        raise MapError(f"missing key(s) {', '.join(missing)}")
    image = meta["image"]
    if not isinstance(image, str) or not image:
        raise MapError(f"key 'image' must be a file name, got {image!r}")
    resolution = _number(meta, "resolution")
    if resolution <= 0:
        raise MapError(f"key 'resolution' must be > 0, got {resolution}")
    origin = meta["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) not in (2, 3):
        raise MapError(f"key 'origin' must be [x, y, yaw], got {origin!r}")
    for i in range(len(origin)):
        _number({f"origin[{i}]": origin[i]}, f"origin[{i}]")
    negate = meta["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise MapError(f"key 'negate' must be 0 or 1, got {negate!r}")
    occ = _number(meta, "occupied_thresh", 0.0, 1.0)
    free_t = _number(meta, "free_thresh", 0.0, 1.0)
    if free_t > occ:
        raise MapError(f"free_thresh {free_t} is above occupied_thresh {occ}")
    mode = meta.get("mode", "trinary")
    if mode not in _ROS_MODES:
        raise MapError(f"key 'mode' must be one of {', '.join(_ROS_MODES)}, got {mode!r}")

    img_path = Path(image) if Path(image).is_absolute() else p.parent / image
    if not img_path.is_file():
        raise MapError(f"image {img_path}: no such file")
    try:
        img = _read_image(img_path)
    except MapError as e:
        raise MapError(f"image {img_path}: {e}") from None
    # map_server averages the colour channels and ignores alpha.
    v = img.astype(np.float64) if img.ndim == 2 else img[:, :, :3].astype(np.float64).mean(axis=2)
    if mode == "raw":
        free = v == 0  # raw pixels are OccupancyGrid values: 0 free, 100 occupied, else unknown
    else:
        occupancy = v / 255.0 if negate else (255.0 - v) / 255.0
        free = occupancy < free_t  # occupied and unknown are both undrivable here
    if not free.any():
        raise MapError(f"image {img_path}: map has no free cell")
    # Rows stay in image order (row 0 = top), the project's [y, x] convention; origin is unused.
    return free, default_start_block(free), resolution
