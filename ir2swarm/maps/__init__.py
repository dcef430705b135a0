"""Ground-truth maps: the type, file loaders and procedural generators."""

from ir2swarm.maps.types import GroundTruth, MapError, default_start_block

__all__ = ["GroundTruth", "MapError", "default_start_block"]
