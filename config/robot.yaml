# The robot: one file read by every node (as ROS parameters, `/**` applies to all of them) and by the
# mechanics tools (simulate_gait, plot_gait, ...). SI units and radians (REP 103).
/**:
  ros__parameters:
    # Joint names (REP 144 style), in model order: phi1 is the front joint, phi2 the rear joint.
    joint_names: [front_joint, rear_joint]

    # Model the estimator integrates: vis (variable inertia snakeboard) or os (original snakeboard).
    system: vis
    # VIS: outer-link distal masses m [kg] and inertias j [kg m^2], outer-link length R [m] (wheel axle
    # to joint), half length H [m] of the centre link, centre-link mass m0 [kg] and inertia j0 [kg m^2]
    # about its middle. m0 = j0 = 0 is the paper's massless centre link. The experiment board has R = 2H.
    m: 1.0
    j: 0.04
    R: 0.2
    H: 0.1
    m0: 0.0
    j0: 0.0
    # OS (original snakeboard, for analysis): board mass M, rotor inertia Jr, wheel-set inertia Jw.
    # The board's own inertia J follows from J + Jr + 2 Jw = M H^2 (the paper's simplification).
    M: 1.0
    Jr: 0.002
    Jw: 0.0005

    # Joint limits every layer enforces: gait feasibility, the generator and the CAN bridge.
    limits:
      position: 2.4        # |phi_i| [rad]
      velocity: 4.0        # |dphi_i/dt| [rad/s]
      acceleration: 40.0   # |d2phi_i/dt2| [rad/s^2]
      singular_margin: 0.05  # smallest allowed sine of the angle between the two wheel constraints
