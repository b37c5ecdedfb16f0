"""
Messages <-> core records: the only code of the nodes that touches message fields.

Nodes turn a received message into core records here, call the core, and
turn the result back into a message here (``docs/interfaces.md`` gives the
layouts). One idea a module:

- :mod:`~smc_tracker.wire.decode`: message-shaped objects (an rclpy message,
  a rosbags-deserialized one, anything with the fields) -> core records,
  every received field checked; no rclpy, so the bag reader uses it too.
- :mod:`~smc_tracker.wire.encode`: core records -> rclpy messages.
- :mod:`~smc_tracker.wire.cdr`: the per-step messages as serialized bytes
  (the CDR fast path), built and read without rclpy.
- :mod:`~smc_tracker.wire.received`: a received message's bytes -> core
  records, through the fast path or else rclpy's deserialization.
- :mod:`~smc_tracker.wire.outgoing`: the values both encoders write (the
  refusal of non-finite numbers, the covariances, the controller_state row).
"""
