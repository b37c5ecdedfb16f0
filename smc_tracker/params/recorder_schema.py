"""
Parameter table of the bag recorder: where, what and how it records.

:data:`RECORDED_TOPICS` is what it records unless told otherwise.
"""

from __future__ import annotations

from smc_tracker import interface as ifc
from smc_tracker.params.spec import ParamSpec

__all__ = ['STORAGES', 'RECORDED_TOPICS', 'recorder_specs']

STORAGES = ('mcap', 'sqlite3')
# what bag_recorder records by default (relative names but the global /clock)
RECORDED_TOPICS = (ifc.REFERENCE, ifc.REFERENCE_PATH, ifc.REFERENCE_FINISHED, ifc.ODOM,
                   ifc.WHEEL_TORQUES, ifc.CMD_VEL, ifc.CONTROLLER_STATE, ifc.CLOCK)


def recorder_specs() -> tuple[ParamSpec, ...]:
    """Return the table of the bag recorder node."""
    ro = True
    return (
        ParamSpec('bag_path', 'string', '',
                  "bag directory to create, which must not exist ('' = bags/rec-<timestamp>)",
                  read_only=ro),
        ParamSpec('storage', 'string', 'mcap', "storage plugin (mcap: as Jazzy's rosbag2)",
                  choices=STORAGES, read_only=ro),
        ParamSpec('topics', 'string_array', list(RECORDED_TOPICS),
                  "topics to record; relative names resolve in the node's namespace",
                  read_only=ro),
        ParamSpec('types', 'string_array', [''],
                  'message type per topic (e.g. nav_msgs/msg/Odometry) to subscribe with until '
                  "the graph shows the publishers' type; [''] or '' entries = the package "
                  'default for that topic', read_only=ro),
        ParamSpec('qos', 'string_array', [''],
                  "publisher QoS per topic, 'reliability[,durability[,depth]]' "
                  "(reliable|best_effort, volatile|transient_local); [''] or '' entries = the "
                  'default of docs/interfaces.md; qos_overrides.<topic>.subscription.<policy> '
                  'parameters win', read_only=ro),
        ParamSpec('flush_interval', 'double', 1.0,
                  'period of durable flushes: a SIGKILL loses at most this much', 's',
                  0.05, 3600.0, read_only=ro),
        ParamSpec('queue_depth', 'int', 1000,
                  'subscription history depth, large so nothing is dropped', 'messages',
                  1, 1000000, read_only=ro),
        ParamSpec('no_publisher_warning', 'double', 5.0,
                  'warn once per topic that has no publisher this long after the start '
                  '(0 = never)', 's', 0.0, 1e6, read_only=ro),
    )
