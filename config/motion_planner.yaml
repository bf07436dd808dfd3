# The motion planner (nodes/motion_planner.py): drives the board to goal_pose cycle by cycle through the
# gait generator. The model and the joint limits come from robot.yaml; load both:
# --params-file robot.yaml --params-file this.
# Under /** (not the node's name): rcl lets a node-named section beat every /** entry, and both
# `--ros-args -p NAME:=VALUE` and launch_ros's parameter dicts are /** entries, so a node-named
# section here would silently win over the command line and the launch arguments.
/**:
  ros__parameters:
    period: 4.0               # duration of one rest-to-rest cycle [s]
    degree: 3                 # Fourier degree of the cycle family (4 (degree - 1) free coefficients)
    tolerance_position: 0.01  # the goal is reached within this distance [m] ...
    tolerance_heading: 0.05   # ... and this heading error [rad]
    max_cycles: 40            # give up after this many cycles
    settle: 0.5               # joints held at home after a cycle before the pose is taken [s]
    closed_loop: true         # re-plan from the measured pose after every cycle (false: plan once)
    identify: true            # closed loop: re-fit j, m0, j0 from everything measured for the goal
    odom_frame: odom          # frame of goal_pose, measured_pose, predicted_pose and planned_path (REP 105)
    generator: gait_generator # name of the gait generator node whose parameters and services are used
    pose_timeout: 0.5         # measured_pose older than this [s]: the estimator's predicted_pose is used
