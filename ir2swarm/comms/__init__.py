"""Communication: link models (proximity, LDPL signal strength), components, routing, channel."""

from ir2swarm.comms.channel import (
    Channel,
    ChannelStats,
    LinkImpairments,
    RouteTable,
    component_labels,
    components,
    routes,
)
from ir2swarm.comms.models import (
    SHADOW_MAX_DB,
    LinkModel,
    PathLossModel,
    ProximityModel,
    make_model,
    segment_obstacle_split,
    segment_obstacle_split_naive,
)

__all__ = [
    "SHADOW_MAX_DB",
    "Channel",
    "ChannelStats",
    "LinkImpairments",
    "LinkModel",
    "PathLossModel",
    "ProximityModel",
    "RouteTable",
    "component_labels",
    "components",
    "make_model",
    "routes",
    "segment_obstacle_split",
    "segment_obstacle_split_naive",
]
