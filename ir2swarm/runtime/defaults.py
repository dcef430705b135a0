"""Runtime defaults that other work switches (one constant each)."""

# The planner `ir2swarm launch` and `robot_agent` use without --planner: the strongest baseline
# until a trained IR2 model beats it. The model shipped in models/ir2.pt does not yet (hybrid:
# S 84 % / D 1549 against pursuit's 100 % / 1173; models/README.md), so this stays "pursuit".
DEFAULT_PLANNER = "pursuit"
