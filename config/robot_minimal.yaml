# The parameters to set for the controller on a real differential-drive robot (velocity mode:
# the drive takes cmd_vel and publishes odom, e.g. Jazzy's diff_drive_controller), and a
# reference to try it on: a 1 m circle at 0.3 m/s that starts at the odometry origin, facing
# +x. Every other parameter takes its default (docs/parameters.md); under each
# ros__parameters line a comment names them.
#   ros2 run smc_tracker reference_publisher --ros-args --params-file robot_minimal.yaml
#   ros2 run smc_tracker smc_controller --ros-args --params-file robot_minimal.yaml \
#     -r odom:=/diff_drive_controller/odom -r cmd_vel:=/diff_drive_controller/cmd_vel
# Torque mode (an effort interface): output_mode: 'torque', joint_order as the effort
# controller's joints, robot.* (mass, inertia, wheel_radius, half_axle) and limits.tau_max
# set to the robot, and -r wheel_torques:=/effort_controller/commands.

/**/reference_publisher:
  ros__parameters:
    # not set here (their defaults: docs/parameters.md): duration, start_mode, start_time,
    #   lockstep, child_frame_id, path_resolution, trajectory_resolution, start.x, start.y,
    #   start.theta, condition1.duration, condition2.w2, figure8.size, figure8.period,
    #   figure8.center_x, figure8.center_y, figure8.duration, excite.duration, excite.v_mean,
    #   excite.v_amp, excite.w_amp, excite.f_min, excite.f_max, excite.ramp, waypoints.file
    trajectory: 'circle'  # trajectory type
    dt: 0.02  # publication period; in lockstep the control period that snaps stamps to k dt [s]
    frame_id: 'odom'  # frame of the reference and the path
    circle.radius: 1.0  # circle radius [m]
    circle.speed: 0.3  # speed along the circle [m/s]
    circle.center_x: 0.0  # circle centre x [m]
    circle.center_y: 1.0  # circle centre y [m]
    circle.phase: -1.5707963267948966  # start angle on the circle [rad]
    circle.duration: 20.0  # duration of the circle [s]

/**/smc_controller:
  ros__parameters:
    # not set here (their defaults: docs/parameters.md): controller, law, k1, k2, l1, l2, alpha,
    #   beta, gamma, p, alpha_power, lambda1, lambda2, lookahead_time, lookahead_filter,
    #   arrival_radius, det_min, boundary_layer, observer_bandwidth, kx, ky, kth, kv, kw,
    #   rest_radius, rest_k_rho, rest_k_alpha, rest_k_phi, rest_kv, rest_kw, rest_boundary,
    #   rest_switch, hold_k_x, hold_k_theta, hold_radius, hold_heading, limits.tau_max,
    #   limits.a_lat_max, robot.mass, robot.inertia, robot.wheel_radius, robot.half_axle, robot.mu,
    #   robot.friction_viscous, robot.friction_coulomb, joint_order, lockstep,
    #   lockstep_command_subscribers, lockstep_state_subscribers, reference_timeout, stop_repeats,
    #   diagnostics_period, reference_input, max_trajectory_points, intake_participant,
    #   measured_period, stamp_tolerance, catch_up_margin, follow_tolerance, cmd_vel_window,
    #   plan.v_max, plan.a_max, plan.lateral_a_max, plan.w_max, plan.spacing, plan.smoothing,
    #   plan.join_distance, goto_speed, managed, speed_limit, goal.xy_tolerance,
    #   goal.yaw_tolerance, goal.stateful, goal.stopped_v, goal.stopped_w, progress.radius,
    #   progress.time
    output_mode: 'cmd_vel'  # torque: publish wheel_torques; cmd_vel: velocity commands, the
    #   measured speed plus the accelerations over one period
    cmd_vel_type: 'stamped'  # cmd_vel message type: stamped (geometry_msgs/TwistStamped) or
    #   unstamped (geometry_msgs/Twist)
    frame_id: 'base_link'  # frame id of the TwistStamped commands
    dt: 0.02  # control period: the step of the aim-point memory and of the cmd_vel integration,
    #   and the timer period with trigger timer [s]
    trigger: 'odom'  # what starts a control step outside lockstep: odom = the arrival of each
    #   odometry message, expected every dt (the default: at 100 Hz it measured an
    #   odometry-to-command latency p50 / p99 of 0.90 / 1.55 ms against 2.13 / 2.65 ms with timer,
    #   docs/performance.md); timer = a timer at dt, on the latest odometry
    limits.v_max: 0.5  # linear velocity limit (0 disables) [m/s]
    limits.w_max: 1.5  # angular velocity limit (0 disables) [rad/s]
    limits.vdot_max: 1.0  # linear acceleration limit (0 disables) [m/s^2]
    limits.wdot_max: 3.0  # angular acceleration limit (0 disables) [rad/s^2]
    odom_timeout: 0.3  # command a stop when no valid odometry came for this long (wall time; 0 =
    #   never; not in lockstep) [s]
    at_end: 'stop'  # after the end of the trajectory, once the robot is within the hold band: hold
    #   = keep publishing the holding command; stop = send the stop stop_repeats times, then no
    #   command until the robot leaves the band or a new trajectory starts (not in lockstep)

# The simulated robot, to try this file first: smc-tracker run --config config/robot_minimal.yaml
# (a real robot runs no sim_robot and ignores this section).
/**/sim_robot:
  ros__parameters:
    # not set here (their defaults: docs/parameters.md): robot.mass, robot.inertia,
    #   robot.wheel_radius, robot.half_axle, cmd_vel_type, joint_order, velocity.vdot_max,
    #   velocity.wdot_max, velocity.time_constant, initial.x, initial.y, initial.theta, initial.v,
    #   initial.w, disturbance.enabled, disturbance.distribution, disturbance.bound,
    #   disturbance.variance, disturbance.period, disturbance.clip, disturbance.seed, frame_id,
    #   child_frame_id, pose_variance, twist_variance, publish_clock, real_time_factor, lockstep,
    #   start_subscribers, lockstep_subscribers, lockstep_resend, command_timeout, max_duration,
    #   diagnostics_period
    input_mode: 'velocity'  # torque: apply wheel_torques; velocity: track cmd_vel with
    #   acceleration limits
    dt: 0.02  # integration step (RK4) and odometry period [s]
