# Parameters of the smc_tracker nodes for the paper's Condition 2 with the proposed law (21),
# the simulated robot in torque mode: one ros__parameters block per node. It sets the
# parameters listed below; under each ros__parameters line a comment names those it does not
# set, which take their schema defaults. Every parameter, with type, range, unit and default:
# docs/parameters.md (generated from smc_tracker/params/schema.py, like the comments here).
# Give it to a node with: --ros-args --params-file config/smc_tracker.yaml
# Keys /**/NODE match the node in any namespace (-r __ns:=/robot1); a bare NODE key would
# match only /NODE. A name a node does not have is refused in its own section; in a
# wildcard section (/**: a bringup file shared by many nodes) it is ignored.
# Doubles need a decimal point (5.0): rclpy refuses an integer for a double parameter.
# Lockstep (deterministic, equals the offline simulation): set lockstep: true in all
# three nodes, publish_clock: true and use_sim_time: true.

/**/reference_publisher:
  ros__parameters:
    # not set here (their defaults: docs/parameters.md): trajectory_resolution
    use_sim_time: false
    trajectory: 'condition2'  # trajectory type
    dt: 0.01  # publication period; in lockstep the control period that snaps stamps to k dt [s]
    duration: 0.0  # length of the run after the start (0 = the trajectory's own duration) [s]
    start_mode: 'odom'  # odom: start at the first odometry; time: at start_time; immediate: at
    #   once
    start_time: 0.0  # clock time of the start (start_mode time) [s]
    lockstep: false  # publish one reference per odometry message, stamped with its stamp
    frame_id: 'odom'  # frame of the reference and the path
    child_frame_id: 'base_link'  # joint name of the reference point (the robot frame it is for)
    path_resolution: 0.05  # time between the poses of reference_path [s]
    start.x: 5.0  # reference start x (condition1/2, arrive, parking) [m]
    start.y: 3.0  # reference start y (condition1/2, arrive, parking) [m]
    start.theta: 0.7853981633974483  # reference start heading (condition1/2, arrive, parking)
    #   [rad]
    condition1.duration: 10.0  # duration of condition 1 [s]
    condition2.w2: -0.5  # w_r of condition 2 on 3 s <= t < 7.7 s (a digit is lost in the paper)
    #   [rad/s]
    circle.radius: 2.0  # circle radius [m]
    circle.speed: 1.0  # speed along the circle [m/s]
    circle.center_x: 0.0  # circle centre x [m]
    circle.center_y: 0.0  # circle centre y [m]
    circle.phase: 0.0  # start angle on the circle [rad]
    circle.duration: 20.0  # duration of the circle [s]
    figure8.size: 2.0  # half-width A of the eight [m]
    figure8.period: 20.0  # time of one full eight [s]
    figure8.center_x: 0.0  # centre x [m]
    figure8.center_y: 0.0  # centre y [m]
    figure8.duration: 20.0  # duration of the eight [s]
    excite.duration: 60.0  # duration of the identification chirps (excite) [s]
    excite.v_mean: 0.3  # mean of the v_r chirp [m/s]
    excite.v_amp: 0.5  # amplitude of the v_r chirp [m/s]
    excite.w_amp: 1.5  # amplitude of the w_r chirp [rad/s]
    excite.f_min: 0.05  # lowest chirp frequency (v_r sweeps up from it, w_r down to it) [Hz]
    excite.f_max: 0.5  # highest chirp frequency: peak accelerations about amp 2 pi f_max [Hz]
    excite.ramp: 2.0  # the chirps ramp up (sin^2) over this at the start and down at the end [s]
    waypoints.file: ''  # waypoint CSV (t,x,y[,theta]); a relative path is taken from the YAML
    #   file's folder (load_config) or the working directory (node)

/**/smc_controller:
  ros__parameters:
    # not set here (their defaults: docs/parameters.md): lambda1, lambda2, boundary_layer,
    #   rest_radius, rest_k_rho, rest_k_alpha, rest_k_phi, rest_kv, rest_kw, rest_boundary,
    #   rest_switch, hold_k_x, hold_k_theta, hold_radius, hold_heading, stop_repeats,
    #   diagnostics_period, at_end, reference_input, max_trajectory_points, intake_participant,
    #   measured_period, stamp_tolerance, catch_up_margin, follow_tolerance, cmd_vel_window,
    #   plan.v_max, plan.a_max, plan.lateral_a_max, plan.w_max, plan.spacing, plan.smoothing,
    #   plan.join_distance, goto_speed, managed, speed_limit, goal.xy_tolerance,
    #   goal.yaw_tolerance, goal.stateful, goal.stopped_v, goal.stopped_w, progress.radius,
    #   progress.time
    use_sim_time: false
    controller: 'smc'  # controller type
    law: 'proposed'  # reaching law: sign (18), power (20), proposed (21)
    k1: 5.0  # reaching gain of s1 (K of (18), (20), (21)) [1/s^2]
    k2: 5.0  # reaching gain of s2 [1/s^2]
    l1: 0.6  # robust gain of s1, above the disturbance bound f_m1 [m/s^2]
    l2: 0.6  # robust gain of s2, above f_m2 [rad/s^2]
    alpha: 0.3  # exponent alpha of |S| in R(S) of the proposed law (21)
    beta: 0.3  # rate beta of the exponential in R(S) of (21)
    gamma: 0.2  # exponent gamma of |S| inside the exponential of (21)
    p: 0.3  # offset P of (21), 0 < P < 1
    alpha_power: 1.5  # exponent of the power-rate law (20)
    # lambda1, lambda2 (slopes of s1, s2 [1/s]) are left to the controller's default:
    # 2.0 for smc, 1.0 (the paper's (15)) for smc-paper; a value set here wins for every
    # controller.
    lookahead_time: 0.2  # look-ahead time tau_L: aim point d = tau_L |v_r| ahead (smc) [s]
    lookahead_filter: 0.3  # time constant of the first-order filter on d (smc) [s]
    arrival_radius: 0.005  # theta_a := theta_r within this distance of the aim point (13) [m]
    det_min: 0.05  # floor on |det| of the 2x2 acceleration system (smc)
    observer_bandwidth: 0.0  # bandwidth L of the disturbance observer: f_hat follows the
    #   difference of commanded and measured acceleration (model mismatch, friction left after
    #   identification) through L / (s + L) and is added to the commanded acceleration; 0 = off
    #   (every controller; meant for torque mode) [1/s]
    kx: 3.0  # Kanayama gain kx [1/s]
    ky: 9.0  # Kanayama gain ky [1/m^2]
    kth: 6.0  # Kanayama gain ktheta [1/m]
    kv: 20.0  # Kanayama velocity-loop gain kv [1/s]
    kw: 20.0  # Kanayama velocity-loop gain kw [1/s]
    limits.v_max: 6.0  # linear velocity limit (0 disables) [m/s]
    limits.w_max: 10.0  # angular velocity limit (0 disables) [rad/s]
    limits.vdot_max: 7.0  # linear acceleration limit (0 disables) [m/s^2]
    limits.wdot_max: 40.0  # angular acceleration limit (0 disables) [rad/s^2]
    limits.tau_max: 1.3  # wheel torque limit, per wheel (0 disables) [N m]
    limits.a_lat_max: 6.0  # lateral (centripetal) acceleration limit |v w| of the velocities
    #   reached in one period, met by cutting the turn rate w (0 disables) [m/s^2]
    robot.mass: 10.0  # robot mass m (model used by the computed torque (9)) [kg]
    robot.inertia: 0.3  # moment of inertia I about the vertical axis (model used by the computed
    #   torque (9)) [kg m^2]
    robot.wheel_radius: 0.05  # wheel radius r (model used by the computed torque (9)) [m]
    robot.half_axle: 0.2  # half the distance between the wheels (the paper's R) (model used by the
    #   computed torque (9)) [m]
    robot.mu: 0.8  # wheel-ground friction coefficient: a wheel slips beyond m g mu / 2; at start
    #   the controller warns when limits.tau_max, vdot_max, wdot_max or a_lat_max ask more (model
    #   used by the computed torque (9))
    robot.friction_viscous: 0.0  # viscous friction c of each wheel joint, compensated in the
    #   torque: F_j = c phi_j + f_c sgn(phi_j), phi_j the wheel speed (identify) (model used by the
    #   computed torque (9)) [N m s/rad]
    robot.friction_coulomb: 0.0  # Coulomb friction f_c of each wheel joint, compensated in the
    #   torque (its sign smoothed over 0.05 rad/s of wheel speed; identify) (model used by the
    #   computed torque (9)) [N m]
    dt: 0.01  # control period: the step of the aim-point memory and of the cmd_vel integration,
    #   and the timer period with trigger timer [s]
    output_mode: 'torque'  # torque: publish wheel_torques; cmd_vel: velocity commands, the
    #   measured speed plus the accelerations over one period
    cmd_vel_type: 'stamped'  # cmd_vel message type: stamped (geometry_msgs/TwistStamped) or
    #   unstamped (geometry_msgs/Twist)
    joint_order: ['right', 'left']  # order of the wheels in the wheel_torques array
    frame_id: 'base_link'  # frame id of the TwistStamped commands
    lockstep: false  # compute exactly once per odometry stamp, with the reference of that stamp
    lockstep_command_subscribers: 1  # lockstep: hold the first command until the command topic has
    #   this many subscribers (the robot; a recorder too, to record every command)
    lockstep_state_subscribers: 0  # lockstep: hold the first command until controller_state has
    #   this many subscribers (a recorder that must get every row; 0 = do not wait)
    trigger: 'odom'  # what starts a control step outside lockstep: odom = the arrival of each
    #   odometry message, expected every dt (the default: at 100 Hz it measured an
    #   odometry-to-command latency p50 / p99 of 0.90 / 1.55 ms against 2.13 / 2.65 ms with timer,
    #   docs/performance.md); timer = a timer at dt, on the latest odometry
    odom_timeout: 0.5  # command a stop when no valid odometry came for this long (wall time; 0 =
    #   never; not in lockstep) [s]
    reference_timeout: 0.5  # command a stop when no valid reference came for this long (wall time;
    #   0 = never; not in lockstep) [s]

/**/sim_robot:
  ros__parameters:
    # not set here (their defaults: docs/parameters.md): diagnostics_period
    use_sim_time: false
    robot.mass: 10.0  # robot mass m (the simulated robot) [kg]
    robot.inertia: 0.3  # moment of inertia I about the vertical axis (the simulated robot) [kg
    #   m^2]
    robot.wheel_radius: 0.05  # wheel radius r (the simulated robot) [m]
    robot.half_axle: 0.2  # half the distance between the wheels (the paper's R) (the simulated
    #   robot) [m]
    dt: 0.01  # integration step (RK4) and odometry period [s]
    input_mode: 'torque'  # torque: apply wheel_torques; velocity: track cmd_vel with acceleration
    #   limits
    cmd_vel_type: 'stamped'  # cmd_vel message type (velocity mode)
    joint_order: ['right', 'left']  # order of the wheels in the wheel_torques array
    velocity.vdot_max: 7.0  # acceleration limit of the velocity tracker and of the stop [m/s^2]
    velocity.wdot_max: 40.0  # angular acceleration limit of the velocity tracker and of the stop
    #   [rad/s^2]
    velocity.time_constant: 0.0  # time constant of the velocity tracker (0 = reach the command in
    #   one step) [s]
    initial.x: 0.0  # initial x [m]
    initial.y: 0.0  # initial y [m]
    initial.theta: 0.0  # initial heading [rad]
    initial.v: 0.0  # initial linear velocity [m/s]
    initial.w: 0.0  # initial angular velocity [rad/s]
    disturbance.enabled: true  # add the disturbance f of Assumption 1
    disturbance.distribution: 'gaussian'  # gaussian: N(0, variance), unbounded unless clipped (the
    #   paper); truncated: N(0, variance) restricted to |f_i| <= bound; uniform: U(-bound, bound)
    disturbance.bound: 0.5  # f_m of truncated and uniform: |f_i| <= bound (keep it below l)
    #   [m/s^2, rad/s^2]
    disturbance.variance: 0.5  # variance of each component of f [(m/s^2)^2, (rad/s^2)^2]
    disturbance.period: 0.01  # a new disturbance sample is drawn every period [s]
    disturbance.clip: 0.0  # gaussian only: clip |f_i| to this (0 = unbounded) [m/s^2, rad/s^2]
    disturbance.seed: 0  # seed of the disturbance sequence
    frame_id: 'odom'  # odometry frame (header.frame_id)
    child_frame_id: 'base_link'  # robot frame (child_frame_id)
    pose_variance: 1.0e-6  # variance on the diagonal of the pose covariance (x, y, yaw;
    #   z/roll/pitch get 1e6) [m^2, rad^2]
    twist_variance: 1.0e-6  # variance on the diagonal of the twist covariance (vx, wz; others get
    #   1e6) [m^2/s^2, rad^2/s^2]
    publish_clock: false  # publish /clock from the simulation time (run the graph on use_sim_time)
    real_time_factor: 1.0  # simulation speed with publish_clock and no lockstep (0 = as fast as
    #   possible)
    lockstep: false  # step only once the command answering the last odometry has arrived
    start_subscribers: 0  # free-running: wait for this many odom subscribers before the first step
    #   (0 = start at once)
    lockstep_subscribers: 2  # lockstep: wait for this many odom subscribers before the first step
    lockstep_resend: 1.0  # lockstep: resend the odometry when no command answered it for this long
    #   (wall time; 0 = never; commands carry the stamp they answer) [s]
    command_timeout: 0.5  # stop (brake to rest) when no command came for this long (0 = never) [s]
    max_duration: 0.0  # stop simulating after this simulated time (0 = never) [s]

/**/bag_recorder:
  ros__parameters:
    # not set here (their defaults: docs/parameters.md): bag_path, storage, topics, types, qos,
    #   flush_interval, queue_depth, no_publisher_warning
    use_sim_time: false

/**/physical_robot:
  ros__parameters:
    use_sim_time: false
    physical.body_mass: 9.0  # chassis mass, its centre of mass at the axle midpoint [kg]
    physical.body_inertia_z: 0.2443  # chassis moment of inertia about the vertical axis [kg m^2]
    physical.body_inertia_x: 0.15  # chassis moment of inertia about the forward axis (roll) [kg
    #   m^2]
    physical.body_inertia_y: 0.12  # chassis moment of inertia about the axle (pitch) [kg m^2]
    physical.wheel_radius: 0.05  # wheel radius r [m]
    physical.half_axle: 0.2  # half the distance between the wheels b [m]
    physical.wheel_mass: 0.5  # mass of each wheel [kg]
    physical.wheel_inertia_axial: 0.000625  # moment of inertia of each wheel about its axle [kg
    #   m^2]
    physical.wheel_inertia_radial: 0.00035  # moment of inertia of each wheel about a diameter [kg
    #   m^2]
    physical.rotor_inertia: 0.00125  # motor rotor inertia reflected to the wheel (MuJoCo's
    #   armature) [kg m^2]
    physical.caster_offset: 0.15  # the two frictionless casters are this far ahead of and behind
    #   the axle [m]
    physical.caster_radius: 0.02  # caster sphere radius (below wheel_radius) [m]
    physical.friction: 0.9  # wheel-ground friction coefficient mu
    physical.viscous: 0.005  # viscous friction of each wheel joint (joint damping) [N m s/rad]
    physical.coulomb: 0.02  # Coulomb friction of each wheel joint (joint frictionloss) [N m]
    physical.tau_max: 1.3  # motor torque limit, each wheel (the default 1.3 is below the 1.51 N m
    #   at which a slipping wheel grips again, docs/design.md section 6.4) [N m]
    physical.timestep: 0.001  # physics step (a divisor of the encoder period) [s]
    physical.contact_time: 0.004  # contact stiffness time constant (MuJoCo solref; at least 2
    #   timestep) [s]
    dt: 0.01  # odometry period: whole encoder periods [s]
    input_mode: torque  # torque: apply wheel_torques to the motors; velocity: cmd_vel through a
    #   per-wheel velocity PI loop
    cmd_vel_type: stamped  # cmd_vel message type (velocity mode)
    joint_order: [right, left]  # order of the wheels in the wheel_torques array
    encoder.ticks_per_rev: 4096  # encoder resolution [ticks/rev]
    encoder.rate: 100.0  # encoder reads per second: the dead reckoning and the PI loop run at it
    #   [Hz]
    encoder.velocity_window: 1  # encoder reads averaged into the odometry velocity
    #   (diff_drive_controller velocity_rolling_window_size)
    velocity.kp: 1.0  # velocity PI proportional gain, each wheel (kp dt over the wheel inertia
    #   about 0.8 at the defaults: 2 is the bound of the sampled loop) [N m s/rad]
    velocity.ki: 10.0  # velocity PI integral gain, each wheel [N m/rad]
    motor.delay: 0.0  # a command reaches the motors this long after it arrived (whole physics
    #   steps) [s]
    settle_time: 0.2  # zero-torque physics before t = 0, to let the contacts come to rest [s]
    initial.x: 0.0  # initial x [m]
    initial.y: 0.0  # initial y [m]
    initial.theta: 0.0  # initial heading [rad]
    frame_id: 'odom'  # odometry frame (header.frame_id)
    child_frame_id: base_link  # robot frame (child_frame_id)
    pose_variance: 1.0e-6  # variance on the diagonal of the pose covariance (x, y, yaw;
    #   z/roll/pitch get 1e6) [m^2, rad^2]
    twist_variance: 1.0e-6  # variance on the diagonal of the twist covariance (vx, wz; others get
    #   1e6) [m^2/s^2, rad^2/s^2]
    publish_clock: false  # publish /clock from the simulation time (run the graph on use_sim_time)
    real_time_factor: 1.0  # simulation speed with publish_clock and no lockstep (0 = as fast as
    #   possible)
    lockstep: false  # step only once the command answering the last odometry has arrived
    start_subscribers: 0  # free-running: wait for this many odom subscribers before the first step
    #   (0 = start at once)
    lockstep_subscribers: 2  # lockstep: wait for this many odom subscribers before the first step
    lockstep_resend: 1.0  # lockstep: resend the odometry when no command answered it for this long
    #   (wall time; 0 = never; commands carry the stamp they answer) [s]
    command_timeout: 0.5  # stop (brake to rest) when no command came for this long (0 = never) [s]
    max_duration: 0.0  # stop simulating after this simulated time (0 = never) [s]
    diagnostics_period: 1.0  # period of the /diagnostics messages (0 = none) [s]
