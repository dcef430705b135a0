# One real robot: python -m robot_agent --hardware --connect tcp/ROUTER:7447 --config configs/robot.yaml [--id K]
# (robot_agent/hardware.py). No world server, no broker: the robot's own stack publishes pose and grid,
# this process publishes goals, and teammates talk directly through the router (the real radio decides).
robot:
  id: 0                  # 0 .. team_size-1; --id K overrides, so the whole team can share this file
  team_size: 3
  run: field             # team key space: ir2/<run>/team/<dst>/<src>, ir2/<run>/robot/<k>/resync
keys:                    # this robot's own stack ({id} = the robot id); payloads: ir2swarm.wire kinds
  pose: robot{id}/pose   # subscribe, kind `pose` from driver/<id>: x, y, yaw (m, rad), frame, stamp
  grid: robot{id}/map    # subscribe, kind `grid` from driver/<id>: ROS OccupancyGrid (int8 data, -1/0..100)
  goal: robot{id}/goal   # publish, kind `goal`: x, y (m) in the map frame, goal_id, stamp
map:                     # the team's shared map frame (the same on every robot: belief deltas index its cells)
  frame: map
  width: 800             # cells
  height: 600
  resolution: 0.05       # metres per cell
  origin: [-20.0, -15.0] # metres: lower-left corner of cell (0, 0); a grid may be any window on this raster
  occupied_from: 50      # occupancy >= 50 is an obstacle (ROS map_server), 0..49 free, -1 unknown
planner:
  name: pursuit          # nearest | pursuit | preplanned | ir2
  knobs: {}              # the planner's own knobs (as planners.<name> in an eval preset)
  graph: {}              # graph overrides (GraphParams, in cells)
decision:
  goal_reached_m: 0.3    # a goal within this radius is reached: decide the next one
  goal_timeout_s: 20.0   # a goal not reached in this long (blocked): decide anew
  replan_s: 0.0          # also decide this often while driving (0: only at goals and time-outs)
  min_interval_s: 0.2    # never decide more often than this
  share_every_s: 1.0     # send teammates our news this often
  link_timeout_s: 3.0    # a teammate heard from within this long counts as connected
  step_s: 1.0            # seconds per planner step (teammate record ages, rendezvous deadlines)
  clock_start: null      # unix time of step 0: set the same on every robot (null: this process's start)
  sensor_range_m: 4.0    # lidar range the planner assumes
