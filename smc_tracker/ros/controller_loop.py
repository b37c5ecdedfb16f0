"""
The controller node's logic without rclpy: inputs in, what to publish out (unit-testable).

:class:`ControllerLoop` holds everything the ``smc_controller`` node decides:
which reference holds at an odometry stamp, when tracking starts, the
aim-point memory, the cmd_vel command, the safety status (stale,
rejected, clock reset), the re-timing after a gap and the hold at rest. The node
(``ros/controller_node.py``) only converts messages (``smc_tracker/wire/``)
and publishes the :class:`Step` records this class returns.

The reference inputs (``reference_input``) and their sampling at a stamp:
:mod:`smc_tracker.ros.loop_reference`.

The cmd_vel command and the memory advance by the measured odometry period
(the median of the last stamp differences), not by the parameter ``dt``: a
robot whose odometry comes at 50 Hz against ``dt`` = 0.01 s would otherwise
get half the acceleration asked for (``docs/interfaces.md``). Lockstep keeps
``dt`` (the offline twin's period) and snaps the trajectory time to k dt.

Guards (``docs/faults.md``):

- the cmd_vel command is the measured speed (the odometry's v, w) plus the
  law's acceleration times the period, within the limits (``cmd_vel_window``
  0, the default): nothing integrates the commands, so a blocked robot or a
  burst of odometry cannot wind them up. With ``cmd_vel_window`` > 0 it is
  the last command plus that change, kept within ``vdot_max *
  cmd_vel_window`` (``wdot_max * ...``) of the measured speed: a robot whose
  velocity loop lags (without integral action) gets the acceleration asked,
  and a blocked robot or a burst at most that window above its speed.
  A :class:`~smc_tracker.ros.safety.FollowWatch` says when the robot does not
  follow them (one log line; ``not_following`` for the diagnostics).
- every odometry message is judged against the node clock (``now``): more
  than ``stamp_tolerance`` ahead of it (a far-future stamp) or behind it (a
  stale message, a stamp never set) it is rejected before the stamp guard sees
  it, so no single message can reject the later ones. Lockstep, where the
  odometry is the clock, judges a stamp against the previous one. Its frame
  must be the frame of the first odometry (the frame every trajectory was
  checked against) on every message.
- after a gap (no tracking step for more than ``odom_timeout`` of odometry
  time: a stalled controller, lost or rejected odometry) the trajectory in
  force is re-timed: its start moves by the gap and it is announced again
  (``on_activate``), so the reference waits where the robot was. After any
  gap (from three periods on), after a stop and after a robot that did not
  follow, the linear speed asked is at most
  ``|v_r| + catch_up_margin`` until the robot is back within
  ``_CAUGHT_UP`` of the reference. Lockstep has no gaps (the robot waits for
  each command) and no bound: it stays the offline simulation.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Any, Callable, NamedTuple

from smc_tracker.core.controllers import (advance_memory, apply_limits, Command, control,
                                          ControllerParams, initial_memory, SAT_V)
from smc_tracker.core.ops import SCALAR
from smc_tracker.core.references import Reference
from smc_tracker.ros import safety
from smc_tracker.ros.loop_reference import ActiveTrajectory, ReferenceSelection
from smc_tracker.ros.safety import (STATUS_CLOCK_RESET, STATUS_INPUT_REJECTED, STATUS_NOT_FINITE,
                                    STATUS_ODOM_STALE, STATUS_REFERENCE_STALE, STATUS_TRACKING,
                                    STATUS_WAITING)

__all__ = ['ControllerLoop', 'LoopConfig', 'Step', 'ActiveTrajectory', 'MODE_HELD']

NS = 1_000_000_000
MODE_HELD = 2            # Command.mode: within the hold band at a resting reference
_PERIODS = 8             # odometry periods in the median of the measured period
_CAUGHT_UP = 0.1         # [m] position error below which the catch-up bound ends
_SLOW_ODOM = 2.0         # a measured odometry period beyond this many dt is warned about (once)


class _CapLimits(NamedTuple):
    """The limits of :func:`apply_limits` with v_max lowered to the catch-up bound."""

    v_max: float
    w_max: float
    vdot_max: float
    wdot_max: float
    tau_max: float
    a_lat_max: float


class _CapParams(NamedTuple):
    """What :func:`apply_limits` reads of the controller parameters."""

    limits: _CapLimits
    dt: float
    robot: Any


@dataclass(frozen=True)
class LoopConfig:
    """Fixed settings of the loop (read-only parameters of the node)."""

    dt: float = 0.01                   # [s] control period (lockstep, timer, first step)
    lockstep: bool = False
    cmd_vel_mode: bool = False
    reference_input: str = 'trajectory'   # 'trajectory' or 'points'
    odom_timeout: float = 0.5          # [s] wall
    reference_timeout: float = 0.5     # [s] wall (points input only)
    max_points: int = 100000           # bound on the points of one trajectory
    measured_period: bool = True       # integrate over the measured odometry period
    stamp_tolerance: float = 1.0       # [s] odometry stamps this far from the clock: rejected
    catch_up_margin: float = 1.0       # [m/s] after a gap: |v| asked <= |v_r| + this
    follow_tolerance: float = 0.5      # [m/s] cmd_vel: not following beyond this deviation
    cmd_vel_window: float = 0.0        # [s] cmd_vel: |v_c - v_measured| <= vdot_max * this


class Step(NamedTuple):
    """What one control period publishes (the node turns it into messages)."""

    stamp: int                         # [ns] odometry stamp answered (or the clock, a stop)
    status: int                        # controller_state.status
    cmd: Command | None                # None: a stop (no command computed)
    v: float                           # [m/s] cmd_vel command (cmd_vel mode)
    w: float                           # [rad/s]
    held: bool                         # the robot is held at a resting reference
    ref: Reference | None              # the reference of the step


class ControllerLoop(ReferenceSelection):
    """The smc_controller's decisions; ``log`` collects (level, text) for the node to log."""

    def __init__(self, prm: ControllerParams, cfg: LoopConfig) -> None:
        """Start with no inputs."""
        self.prm = prm
        self.cfg = cfg
        self.log: list[tuple[str, str]] = []
        self.rejected = 0
        self.steps = 0
        self.status_latch = safety.EventLatch()
        self.clock_watch = safety.ClockWatch()
        self.on_activate: Callable[[ActiveTrajectory], None] | None = None
        self.odom_slow = False   # the odometry period was last found beyond _SLOW_ODOM dt
        self.reset()

    # state --------------------------------------------------------------------------------
    def reset(self) -> None:
        """
        Forget inputs and controller memory (start, clock reset).

        Received trajectories are kept (a latched trajectory is not sent
        again): the newest one that started on receipt starts again on the
        next step, scheduled ones keep their start.
        """
        kept = [a for a in getattr(self, 'trajs', []) if not a.on_receipt]
        newest = getattr(self, 'trajs', [])[-1:] if getattr(self, 'trajs', []) else []
        if newest and newest[0].on_receipt:
            newest[0].start = None
            kept.append(newest[0])
        self.memory: Any = None                        # opaque controller memory
        self.follow = safety.FollowWatch(self.cfg.follow_tolerance)
        self.last_tracked: int | None = None           # [ns] stamp of the last tracking step
        self.catching_up = False                       # the catch-up bound holds (a gap)
        self.cap_bound = False                         # ... and bound a command
        self.step_state: tuple[float, ...] = ()        # odometry state of the last step
        self.warp: Any = None       # speed-limit re-timing of the trajectory in force
        self.speed_limit = 0.0      # [m/s] cmd_vel command bound (0: none)
        self.last_cmd: tuple[float, float] | None = None   # [m/s, rad/s] last cmd_vel sent
        self.odom: tuple[int, tuple[float, ...]] | None = None
        self.odom_frame = ''                           # the first odometry's frame
        self.periods: deque[int] = deque(maxlen=_PERIODS)  # [ns] measured odometry periods
        self.trajs: list[ActiveTrajectory] = sorted(kept, key=lambda a: a.seq)
        self.seq = max((a.seq for a in self.trajs), default=0)
        self.points: list[tuple[int, Reference]] = []  # points input, by stamp
        self.odoms: list[tuple[int, tuple[float, ...]]] = []  # lockstep: unanswered
        self.last_answered: int | None = None
        self.odom_guard = safety.StampGuard()
        self.ref_guard = safety.StampGuard()
        self.odom_fresh = safety.Freshness()
        self.ref_fresh = safety.Freshness()
        self.odom_rejected = False
        self.ref_rejected = False
        self.finished = False                          # points input: reference_finished
        self._prm_dt: tuple[float, ControllerParams] | None = None

    def set_params(self, prm: ControllerParams) -> None:
        """Take new controller parameters (run-time change)."""
        self.prm = prm
        self._prm_dt = None

    # inputs -------------------------------------------------------------------------------
    def reject(self, what: str, reason: str) -> None:
        """Count a rejected message; log the first of each run of rejections of an input."""
        self.rejected += 1
        first = not (self.odom_rejected if what == 'odom' else self.ref_rejected)
        if what == 'odom':
            self.odom_rejected = True
        else:
            self.ref_rejected = True
        if first:   # the one line of a run (status 4 adds none)
            self.log.append(('warning', f'{what} rejected ({self.rejected} so far): {reason};'
                                        f' status {STATUS_INPUT_REJECTED}, commanding a stop '
                                        f'until a valid {what} comes'))

    def answered(self, stamp: int) -> bool:
        """Say whether the odometry of this stamp [ns] got its answer already: a resend."""
        return (self.cfg.lockstep and self.last_answered is not None
                and stamp <= self.last_answered)

    def check_odometry(self, stamp: int, frame: str, now: int | None) -> str:
        """
        Judge an odometry's stamp [ns] and frame: '' when they hold, else the reason not.

        The stamp against the node clock ``now`` [ns] (None: not judged), or
        in lockstep against the previous stamp (the odometry is the clock);
        the frame against the first odometry's frame, on every message.
        """
        tol = int(round(self.cfg.stamp_tolerance * NS))
        if self.cfg.lockstep:
            last = self.odom_guard.last
            if last is not None and stamp > last + tol:
                return (f'stamp {stamp} ns is {(stamp - last) / NS:.3f} s after the previous '
                        f'one; valid: within {self.cfg.stamp_tolerance} s of it')
        elif now is not None:
            why = safety.stamp_against_clock(stamp, now, tol)
            if why:
                return why
        if frame and self.odom_frame and frame != self.odom_frame:
            return (f'frame_id {frame!r} is not the odometry frame {self.odom_frame!r} (the '
                    'frame of the trajectories)')
        return ''

    def on_odometry(self, stamp: int, state: tuple[float, ...], frame: str,
                    wall: float, now: int | None = None) -> bool:
        """
        Take a valid odometry; False when it is rejected (with the reason logged once).

        Rejected: a stamp or frame :meth:`check_odometry` refuses (``now`` [ns]:
        the node clock), a stamp before the last accepted one.
        """
        why = self.check_odometry(stamp, frame, now)
        if why:
            self.reject('odom', why)
            return False
        if not self.odom_guard.accept(stamp):
            self.reject('odom', f'stamp {stamp} ns before the last one ({self.odom_guard.last}'
                                ' ns)')
            return False
        if self.odom is not None and stamp > self.odom[0]:
            self.periods.append(stamp - self.odom[0])
        self.odom_rejected = False
        self.odom = (stamp, state)
        if frame and not self.odom_frame:
            # trajectories taken before the first odometry: their frame is checked now
            bad = [a for a in self.trajs if a.frame and a.frame != frame]
            self.trajs = [a for a in self.trajs if not (a.frame and a.frame != frame)]
            for a in bad:
                self.trajectory_error(a.source, f'frame_id {a.frame!r} is not the odometry '
                                                f'frame {frame!r}')
        if frame and not self.odom_frame:
            self.odom_frame = frame
        self.odom_fresh.note(wall)
        if self.cfg.lockstep:
            self.odoms.append((stamp, state))
        else:
            self._check_period()
        return True

    def _check_period(self) -> None:
        """
        Warn once when the odometry comes much slower than ``dt`` (median of the last periods).

        The law's period follows the measured odometry period only up to
        10 dt (:meth:`period`); a slower robot gets commands built for a
        shorter period than they last. One warning when the median goes
        beyond ``_SLOW_ODOM`` dt, another only after it came back below.
        """
        periods = self.periods
        if len(periods) < (periods.maxlen or 0):
            return
        med = sorted(periods)[len(periods) // 2] / NS   # [s]
        slow = med > _SLOW_ODOM * self.cfg.dt
        if slow and not self.odom_slow:
            self.log.append((
                'warning', f'odometry period {med:.3g} s (median of the last {len(periods)}) '
                           f'is more than {_SLOW_ODOM:g} x dt = {_SLOW_ODOM * self.cfg.dt:g} s: '
                           f'the law integrates over at most {min(10.0 * self.cfg.dt, 1.0):g} '
                           's; set dt near the odometry period'))
        self.odom_slow = slow

    # control --------------------------------------------------------------------------------
    def _report(self, status: int, detail: str = '') -> None:
        if self.status_latch.enter(status):
            text = safety.STATUS_TEXT.get(status, str(status))
            if status == STATUS_TRACKING:
                self.log.append(('info', f'status {status}: {text}'))
            elif status == STATUS_WAITING:
                self.log.append(('info', f'status {status}: {text}{detail}'))
            elif status == STATUS_INPUT_REJECTED:
                pass   # the rejection's own line (reject) names it and the stop
            else:
                self.log.append(('warning', f'status {status}: {text}{detail}; '
                                            'commanding a stop'))

    def safety_status(self, wall: float) -> tuple[int, str]:
        """Return the status of a period from the inputs' freshness, and its detail text."""
        c = self.cfg
        points = c.reference_input == 'points'
        status = safety.decide_status(
            self.odom is not None, self.have_reference(),
            False if c.lockstep else self.odom_fresh.stale(wall, c.odom_timeout),
            points and not c.lockstep and not self.finished
            and self.ref_fresh.stale(wall, c.reference_timeout),
            self.odom_rejected or self.ref_rejected)
        detail = ''
        if status == STATUS_ODOM_STALE:
            detail = f': no valid odometry for more than {c.odom_timeout} s'
        elif status == STATUS_REFERENCE_STALE:
            detail = f': no valid reference for more than {c.reference_timeout} s'
        elif status == STATUS_WAITING:
            missing = [n for n, ok in (('odom', self.odom is not None),
                                       (c.reference_input, self.have_reference())) if not ok]
            detail = f' ({", ".join(missing)})'
        return status, detail

    def stop(self, stamp: int, status: int, detail: str = '') -> Step:
        """Return a stop period: zero velocity / braking torque; the follow watch forgets."""
        self._report(status, detail)
        self.follow.forget()
        self.last_cmd = None      # the next command starts from the measured speed
        if self.last_tracked is not None:
            self.catching_up = True   # tracking resumes bounded
        return Step(max(0, stamp), status, None, 0.0, 0.0, False, None)

    def period(self) -> float:
        """Return the period [s] one command is expected to last."""
        if self.cfg.lockstep or not self.cfg.measured_period or not self.periods:
            return self.cfg.dt
        # statistics.median, without its overhead (a call every control step)
        s = sorted(self.periods)
        n = len(s)
        med = (s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2) / NS
        return min(max(med, 0.1 * self.cfg.dt), 10.0 * self.cfg.dt, 1.0)

    def _params_for(self, period: float) -> ControllerParams:
        if abs(period - self.prm.dt) <= 1e-3 * self.prm.dt:
            return self.prm
        if self._prm_dt is None or self._prm_dt[0] != period:
            # only dt changes, to a period period() keeps in [0.1 dt, min(10 dt, 1 s)]:
            # a copy with dt set skips the full validation with_() would run (0.2 ms a
            # step, each step in real time, where the measured period jitters)
            # (copy.copy of the frozen dataclass took 10-25 us; a __dict__ copy is the same)
            prm = object.__new__(type(self.prm))
            prm.__dict__.update(self.prm.__dict__)
            object.__setattr__(prm, 'dt', period)
            self._prm_dt = (period, prm)
        return self._prm_dt[1]

    def _catch_up(self, cmd: Command, state: tuple[float, ...], ref: Reference,
                  prm: ControllerParams, period: float) -> Command:
        """
        Bound the speed asked to ``|v_r| + catch_up_margin`` while catching up after a gap.

        The bound is the velocity limit of :func:`apply_limits` lowered for
        this step (the accelerations and torques recomputed), so the speed
        reached in one period is within it, or no faster than the robot is.
        It holds until the position error is below ``_CAUGHT_UP`` and the robot
        follows its commands.
        """
        if math.hypot(float(cmd.xe), float(cmd.ye)) < _CAUGHT_UP \
                and not self.follow.not_following:
            self.catching_up = False
            if self.cap_bound:
                self.log.append(('info', 'caught up: the speed is bounded by the limits '
                                         'again'))
            self.cap_bound = False
            return cmd
        lim = prm.limits
        cap = abs(ref.v) + self.cfg.catch_up_margin
        if lim.v_max > 0.0:
            cap = min(cap, lim.v_max)
        if abs(state[3] + cmd.vdot * period) <= cap:
            return cmd
        if not self.cap_bound:
            self.cap_bound = True
            self.log.append(('info', f'catching up after a gap: speed bounded to |v_r| + '
                                     f'{self.cfg.catch_up_margin} m/s'))
        caps = _CapLimits(cap, lim.w_max, lim.vdot_max, lim.wdot_max, lim.tau_max,
                          lim.a_lat_max)
        vdot, wdot, tau_r, tau_l, sat = apply_limits(SCALAR, cmd.vdot, cmd.wdot, state[3],
                                                     state[4], _CapParams(caps, period,
                                                                          prm.robot))
        return cmd._replace(vdot=vdot, wdot=wdot, tau_r=tau_r, tau_l=tau_l, u1=vdot - ref.a,
                            u2=wdot - ref.alpha, saturation=int(cmd.saturation) | SAT_V)

    def compute(self, stamp: int, state: tuple[float, ...], ref: Reference) -> Step:
        """
        One control step on (odometry, reference).

        cmd_vel: v = v_measured + vdot T, w = w_measured + wdot T (T the
        period), or with ``cmd_vel_window`` > 0 from the last command within a
        window of the measured v, w (:meth:`_integrated`), within the limits.
        """
        period = self.period()
        prm = self._params_for(period)
        memory = initial_memory(ref, prm) if self.memory is None else self.memory
        cmd = control(state, ref, memory, prm, SCALAR)
        if self.catching_up and self.cfg.catch_up_margin > 0.0 and not self.cfg.lockstep:
            cmd = self._catch_up(cmd, state, ref, prm, period)
        held = int(getattr(cmd, 'mode', 0)) == MODE_HELD
        v = w = 0.0
        if self.cfg.cmd_vel_mode:
            change = self.follow.update(stamp, state[3])
            if change is not None:
                self._follow_changed(change, state[3])
            if held:
                # the hold law's velocity targets (core _hold): v_c = hold_k_x x_e,
                # w_c = hold_k_theta theta_e, so the robot's velocity loop pulls the pose in
                # (a zero command would leave it where it entered the band)
                v = prm.hold_k_x * float(cmd.xe)
                w = prm.hold_k_theta * float(cmd.the)
            else:
                lim = prm.limits
                v, w = self._integrated(state, cmd, period)
                if lim.v_max > 0.0:
                    v = min(max(v, -lim.v_max), lim.v_max)
                if lim.w_max > 0.0:
                    w = min(max(w, -lim.w_max), lim.w_max)
                if self.catching_up and self.cfg.catch_up_margin > 0.0 and not self.cfg.lockstep:
                    cap = abs(ref.v) + self.cfg.catch_up_margin   # on the velocity itself
                    if abs(v) > cap and not self.cap_bound:
                        self.cap_bound = True
                        self.log.append(('info', 'catching up after a gap: speed bounded to '
                                                 f'|v_r| + {self.cfg.catch_up_margin} m/s'))
                    v = min(max(v, -cap), cap)
                if self.speed_limit > 0.0:
                    v = min(max(v, -self.speed_limit), self.speed_limit)
        finite = all(map(math.isfinite, cmd)) and math.isfinite(v) and math.isfinite(w)
        bad = [] if finite else [n for n, val in zip(Command._fields, cmd)
                                 if isinstance(val, float) and not math.isfinite(val)]
        if not finite:
            what = ', '.join(bad) if bad else 'cmd_vel'
            self.steps += 1
            return self.stop(stamp, STATUS_NOT_FINITE, f': {what} not finite')
        self._report(STATUS_TRACKING)
        self.step_state = state   # the odometry state of this step (goal / progress checks)
        self.memory = advance_memory(memory, cmd, period)
        if self.cfg.cmd_vel_mode:
            self.last_cmd = (v, w)
            # the change asked; with a window, the law's (one period of its acceleration:
            # the command leads a lagging robot's speed, and stays at the window's edge on
            # a blocked one)
            integrated = self.cfg.cmd_vel_window > 0.0 and not held
            self.follow.asked(stamp, state[3],
                              float(cmd.vdot) * period if integrated else v - state[3])
        self.last_tracked = stamp
        self.steps += 1
        return Step(stamp, STATUS_TRACKING, cmd, v, w, held, ref)

    def _integrated(self, state: tuple[float, ...], cmd: Command,
                    period: float) -> tuple[float, float]:
        """
        Return the cmd_vel (v, w): integrated from the last command, near the measured speed.

        v_c = v_c,prev + vdot T, then |v_c - v_measured| <= a_v T_w (and the
        same for w with a_w): T the period, T_w = ``cmd_vel_window``, a_v, a_w
        the acceleration limits ``vdot_max``, ``wdot_max`` (where a limit is
        off, the law's |vdot|, |wdot| of the step). A robot whose velocity
        loop lags its command by less than T_w gets the acceleration the law
        asks (the command leads the measured speed by a tau, the lag tau); a
        blocked robot or a burst of odometry gets at most a_v T_w above the
        measured speed (no wind-up). The first command (and the first after
        a stop) starts from the measured speed. T_w = 0: the measured speed
        plus one period of acceleration.
        """
        vdot, wdot = float(cmd.vdot), float(cmd.wdot)
        v_m, w_m = state[3], state[4]
        win = self.cfg.cmd_vel_window
        if self.last_cmd is None or win <= 0.0:
            return v_m + vdot * period, w_m + wdot * period
        lim = self.prm.limits
        dv = (lim.vdot_max if lim.vdot_max > 0.0 else abs(vdot)) * win
        dw = (lim.wdot_max if lim.wdot_max > 0.0 else abs(wdot)) * win
        dv = max(dv, abs(vdot) * period)   # never less than one period of the law's
        dw = max(dw, abs(wdot) * period)
        v = min(max(self.last_cmd[0] + vdot * period, v_m - dv), v_m + dv)
        w = min(max(self.last_cmd[1] + wdot * period, w_m - dw), w_m + dw)
        return v, w

    def _follow_changed(self, not_following: bool, v: float) -> None:
        if not_following:
            self.catching_up = True
            asked, made = self.follow.shortfall
            self.log.append(('warning', f'robot not following the commands: over the last '
                                        f'{self.follow.window_ns / NS:.2f} s they asked '
                                        f'{asked:+.3f} m/s of speed change, it made '
                                        f'{made:+.3f} m/s (measured v = {v:.3f} m/s; each '
                                        'command is the measured speed plus one period of '
                                        'acceleration, the speed bounded by the catch-up '
                                        'margin once it moves)'))
        else:
            self.log.append(('info', 'robot following the commands again'))

    @property
    def not_following(self) -> bool:
        """Whether the robot is not following its cmd_vel commands (FollowWatch)."""
        return self.follow.not_following

    def _gap_ns(self) -> int:
        """Return the odometry time [ns] without tracking after which the reference is re-timed."""
        limit = self.cfg.odom_timeout if self.cfg.odom_timeout > 0.0 else 0.5
        return int(round(max(limit, 3.0 * self.period()) * NS))

    def _retime(self, stamp: int) -> None:
        """After a gap up to ``stamp`` [ns]: move the trajectory in force by the gap."""
        last = self.last_tracked
        assert last is not None
        gap = stamp - last
        self.catching_up = True
        if self.cfg.reference_input != 'trajectory':
            return   # a stream is timed by its publisher: the bound holds
        due = [a for a in self.trajs if a.start is not None and a.start <= last]
        if not due:
            return
        cur = max(due, key=lambda a: a.seq)
        assert cur.start is not None
        if (last - cur.start) / NS > cur.traj.duration:
            return   # over: its last pose, at rest, does not move
        shift = gap - int(round(self.period() * NS))
        cur.start += shift   # announced again by _current (announced != start)
        self.log.append(('warning', f'no tracking for {gap / NS:.3f} s of odometry time: '
                                    f'the {cur.source} is re-timed by {shift / NS:.3f} s'))

    def step_on(self, stamp: int, state: tuple[float, ...], wall: float,
                now: int | None = None) -> Step:
        """Run a control step on odometry (``stamp``, ``state``), or return a stop."""
        status, detail = self.safety_status(wall)
        if status == STATUS_TRACKING and now is not None and not self.cfg.lockstep:
            why = safety.stamp_against_clock(stamp, now,
                                             int(round(self.cfg.stamp_tolerance * NS)))
            if why:   # the latest odometry grew old against the clock
                status, detail = STATUS_ODOM_STALE, f': latest odometry {why}'
        if status != STATUS_TRACKING:
            return self.stop(stamp if now is None else now, status, detail)
        if self.last_tracked is not None:
            gap = stamp - self.last_tracked
            if gap > self._gap_ns():
                self._retime(stamp)
            elif gap > 3.0 * self.period() * NS:
                self.catching_up = True   # a shorter gap: not re-timed, the speed bounded
        ref = self.reference_at(stamp)
        if ref is None:
            return self.stop(stamp if now is None else now, STATUS_WAITING,
                             f' (no {self.cfg.reference_input} for {stamp / NS:.3f} s yet)')
        return self.compute(stamp, state, ref)

    def tick(self, now: int, wall: float) -> Step:
        """Run a step on the latest odometry (odometry arrival or timer), or return a stop."""
        if self.clock_watch.update(now):
            step = self.stop(now, STATUS_CLOCK_RESET,
                             f': clock went back to {now * 1e-9:.3f} s; re-initialising')
            self.reset()
            return step
        if self.odom is None:
            status, detail = self.safety_status(wall)
            return self.stop(now, status, detail)
        stamp, state = self.odom
        return self.step_on(stamp, state, wall, now)

    def lockstep_steps(self, wall: float) -> list[Step]:
        """Lockstep: answer every queued odometry whose reference is known, in order."""
        out: list[Step] = []
        while self.odoms:
            stamp, state = self.odoms[0]
            ref = self.reference_at(stamp)
            if ref is None:
                break
            self.odoms.pop(0)
            self.last_answered = stamp
            out.append(self.compute(stamp, state, ref))
            self.points = [p for p in self.points if p[0] >= stamp]
        return out

    def watchdog_status(self, wall: float) -> tuple[int, str]:
        """Return the status while no step runs (for the steady-clock watchdog)."""
        return self.safety_status(wall)
