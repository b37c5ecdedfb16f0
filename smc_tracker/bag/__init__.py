"""
Recorded rosbag2 bags of this package's topics, read with ``rosbags`` (no rclpy).

Modules, one idea each: :mod:`.access` (opening a bag, its types, its topics
by name), :mod:`.salvage` (what a scan of a damaged bag recovers) and
:mod:`.mcap_scan` (its MCAP record parser), :mod:`.run_data` (one run's
numbers as arrays), :mod:`.reference` (the reference at the odometry stamps),
:mod:`.read` (a run's topics into arrays), :mod:`.progress` (the progress bar
of a long read) and :mod:`.republish` (the messages published again with
their recorded timing, rclpy).
"""
