"""One robot: belief, teammate records, hierarchical graph and planner (`python -m robot_agent`)."""
