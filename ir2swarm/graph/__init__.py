"""Hierarchical exploration graph: lattice viewpoints, dense local graph, sparse global graph."""

from ir2swarm.graph.combined import CombinedGraph
from ir2swarm.graph.hierarchical import HierarchicalGraph
from ir2swarm.graph.los import segments_clear
from ir2swarm.graph.params import GraphParams

__all__ = ["CombinedGraph", "GraphParams", "HierarchicalGraph", "segments_clear"]
