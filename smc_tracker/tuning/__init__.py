"""Gain tuning from batched simulation (``smc-tracker tune``); no ROS import."""
