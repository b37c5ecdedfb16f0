"""
Parameter table of the reference publisher: which trajectory, its shape, when it starts.

The shapes' defaults come from the core trajectories
(:class:`~smc_tracker.core.references.Circle`,
:class:`~smc_tracker.core.references.FigureEight`,
:class:`~smc_tracker.core.excite.Excite`); the builder of the trajectory
from a node's values is :func:`smc_tracker.params.builders.trajectory_from`.
"""

from __future__ import annotations

from dataclasses import fields
import math
from types import SimpleNamespace

from smc_tracker.core.excite import Excite
from smc_tracker.core.references import Circle, FigureEight
from smc_tracker.params.spec import NODE_DT, ParamSpec

__all__ = ['TRAJECTORIES', 'START_MODES', 'reference_specs']

TRAJECTORIES = ('condition1', 'condition2', 'circle', 'figure8', 'arrive', 'parking',
                'waypoints', 'excite')
START_MODES = ('odom', 'time', 'immediate')

# the field defaults of Excite, read without building its pose grid
_EXCITE_DEFAULTS = SimpleNamespace(**{f.name: f.default for f in fields(Excite)})


def reference_specs() -> tuple[ParamSpec, ...]:
    """Return the table of the reference publisher node."""
    c = Circle()
    f8 = FigureEight()
    ex = _EXCITE_DEFAULTS
    ro = True
    return (
        ParamSpec('trajectory', 'string', 'condition2', 'trajectory type', '',
                  choices=TRAJECTORIES, read_only=ro),
        ParamSpec('dt', 'double', NODE_DT,
                  'publication period; in lockstep the control period that snaps stamps to '
                  'k dt', 's', 1e-4, 10.0, read_only=ro),
        ParamSpec('duration', 'double', 0.0,
                  "length of the run after the start (0 = the trajectory's own duration)", 's',
                  0.0, 1e6, read_only=ro),
        ParamSpec('start_mode', 'string', 'odom',
                  'odom: start at the first odometry; time: at start_time; immediate: at once',
                  '', choices=START_MODES, read_only=ro),
        ParamSpec('start_time', 'double', 0.0, 'clock time of the start (start_mode time)', 's',
                  0.0, 1e12, read_only=ro),
        ParamSpec('lockstep', 'bool', False,
                  'publish one reference per odometry message, stamped with its stamp',
                  read_only=ro),
        ParamSpec('frame_id', 'string', 'odom', 'frame of the reference and the path',
                  read_only=ro),
        ParamSpec('child_frame_id', 'string', 'base_link',
                  'joint name of the reference point (the robot frame it is for)', read_only=ro),
        ParamSpec('path_resolution', 'double', 0.05, 'time between the poses of reference_path',
                  's', 1e-3, 100.0, read_only=ro),
        ParamSpec('trajectory_resolution', 'double', 0.05,
                  'time between the points of the trajectory message (the velocity steps and '
                  'waypoint knots are added)', 's', 1e-3, 100.0, read_only=ro),
        ParamSpec('start.x', 'double', 5.0, 'reference start x (condition1/2, arrive, parking)',
                  'm', -1e6, 1e6, read_only=ro),
        ParamSpec('start.y', 'double', 3.0, 'reference start y (condition1/2, arrive, parking)',
                  'm', -1e6, 1e6, read_only=ro),
        ParamSpec('start.theta', 'double', math.pi / 4,
                  'reference start heading (condition1/2, arrive, parking)',
                  'rad', -1e3, 1e3, read_only=ro),
        ParamSpec('condition1.duration', 'double', 10.0, 'duration of condition 1', 's', 0.0,
                  1e6, True, read_only=ro),
        ParamSpec('condition2.w2', 'double', -0.5,
                  'w_r of condition 2 on 3 s <= t < 7.7 s (a digit is lost in the paper)',
                  'rad/s', -100.0, 100.0, read_only=ro),
        ParamSpec('circle.radius', 'double', float(c.radius), 'circle radius', 'm', 0.0, 1e6,
                  True, read_only=ro),
        ParamSpec('circle.speed', 'double', float(c.speed), 'speed along the circle', 'm/s',
                  -1e3, 1e3, read_only=ro),
        ParamSpec('circle.center_x', 'double', float(c.center[0]), 'circle centre x', 'm',
                  -1e6, 1e6, read_only=ro),
        ParamSpec('circle.center_y', 'double', float(c.center[1]), 'circle centre y', 'm',
                  -1e6, 1e6, read_only=ro),
        ParamSpec('circle.phase', 'double', float(c.phase), 'start angle on the circle', 'rad',
                  -1e3, 1e3, read_only=ro),
        ParamSpec('circle.duration', 'double', float(c.duration), 'duration of the circle', 's',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('figure8.size', 'double', float(f8.size), 'half-width A of the eight', 'm',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('figure8.period', 'double', float(f8.period), 'time of one full eight', 's',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('figure8.center_x', 'double', float(f8.center[0]), 'centre x', 'm', -1e6,
                  1e6, read_only=ro),
        ParamSpec('figure8.center_y', 'double', float(f8.center[1]), 'centre y', 'm', -1e6,
                  1e6, read_only=ro),
        ParamSpec('figure8.duration', 'double', float(f8.duration), 'duration of the eight',
                  's', 0.0, 1e6, True, read_only=ro),
        ParamSpec('excite.duration', 'double', float(ex.duration),
                  'duration of the identification chirps (excite)', 's', 0.0, 1e6, True,
                  read_only=ro),
        ParamSpec('excite.v_mean', 'double', float(ex.v_mean), 'mean of the v_r chirp', 'm/s',
                  -100.0, 100.0, read_only=ro),
        ParamSpec('excite.v_amp', 'double', float(ex.v_amp), 'amplitude of the v_r chirp', 'm/s',
                  0.0, 100.0, read_only=ro),
        ParamSpec('excite.w_amp', 'double', float(ex.w_amp), 'amplitude of the w_r chirp',
                  'rad/s', 0.0, 100.0, read_only=ro),
        ParamSpec('excite.f_min', 'double', float(ex.f_min),
                  'lowest chirp frequency (v_r sweeps up from it, w_r down to it)', 'Hz',
                  0.0, 100.0, True, read_only=ro),
        ParamSpec('excite.f_max', 'double', float(ex.f_max),
                  'highest chirp frequency: peak accelerations about amp 2 pi f_max', 'Hz',
                  0.0, 100.0, True, read_only=ro),
        ParamSpec('excite.ramp', 'double', float(ex.ramp),
                  'the chirps ramp up (sin^2) over this at the start and down at the end', 's',
                  0.0, 1e6, True, read_only=ro),
        ParamSpec('waypoints.file', 'string', '',
                  "waypoint CSV (t,x,y[,theta]); a relative path is taken from the YAML file's "
                  'folder (load_config) or the working directory (node)', read_only=ro),
    )
