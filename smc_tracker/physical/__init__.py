"""
A differential-drive robot on MuJoCo physics (the ``physical_robot`` node's logic, no rclpy).

:mod:`~smc_tracker.physical.model` builds the MuJoCo model from parameters
and steps it (wheel encoders, dead-reckoning odometry, ground truth, the
per-wheel velocity PI loop); :mod:`~smc_tracker.physical.loop` holds the
node's decisions (command in force, refusals, lockstep protocol, end).
``mujoco`` is the optional extra ``physical``.
"""
