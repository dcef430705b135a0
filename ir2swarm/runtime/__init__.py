"""The Zenoh swarm runtime: session helpers, process plumbing and `ir2swarm launch`.

The processes themselves are the packages `world_server`, `robot_agent` and `comms_broker`; the key
space and wire format are `ir2swarm.wire`. Everything here is wiring: the algorithms stay in the core.
"""
