"""Ground-truth maps: the type, file loaders and procedural generators."""

from ir2swarm.maps.generate import KINDS, generate
from ir2swarm.maps.io import load_map, load_map_folder, save_png
from ir2swarm.maps.types import GroundTruth, MapError, default_start_block

__all__ = [
    "GroundTruth",
    "KINDS",
    "MapError",
    "default_start_block",
    "generate",
    "load_map",
    "load_map_folder",
    "save_png",
]
