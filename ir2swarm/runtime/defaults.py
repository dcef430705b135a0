"""Runtime defaults that other work switches (one constant each)."""

# The planner `ir2swarm launch` and `robot_agent` use without --planner: the strongest baseline
# until a trained IR2 model ships; then switch this to "ir2".
DEFAULT_PLANNER = "pursuit"
