"""ir2swarm: multi-robot exploration under sparse, intermittent connectivity (IR2)."""

__version__ = "0.1.0"
