"""Runtime defaults that other work switches (one constant each)."""

# The planner `ir2swarm launch` and `robot_agent` use without --planner: the strongest baseline
# until a trained IR2 model beats it. The model shipped in models/ir2.pt does not yet (500 maps
# per preset: level on hybrid, D 1190.7 vs 1190.7; ahead on corridor, 3301 vs 3341; behind on
# complex; models/README.md), so this stays "pursuit".
DEFAULT_PLANNER = "pursuit"
