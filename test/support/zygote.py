"""
Node processes forked from a parent that has already imported rclpy and the nodes (a zygote).

A test graph starts a node as its own process, as ``ros2 run`` does. A fresh
interpreter spends about 0.6 s of CPU importing rclpy, the messages, numpy and
the package before the node's ``main()`` runs; the suite starts about 200 such
processes. Here each is forked instead from a ``multiprocessing`` fork server
that imported those modules once (``set_forkserver_preload``): the child is a
process of its own, with its own environment (``ROS_DOMAIN_ID``), session,
log file and ``sys.argv``, and calls the preloaded module's ``main()``, so rclpy
is initialised in the child alone. What stays with real interpreters: the
console scripts and ``python -m`` runs of test_end_to_end, test_colcon_build
and the CLI, and the benchmarks.

:class:`ForkedNode` answers the part of :class:`subprocess.Popen` the tests use
(``pid``, ``poll``, ``wait``, ``send_signal``, ``kill``, ``terminate``,
``returncode``, ``communicate``). :func:`start_node_process` takes the place of
``smc_tracker.launcher.processes.start_node_process`` (a test patches it into
the launcher or the benchmarks, run in the test's process): the command line
``node_command`` builds is forked, ``python -m cProfile -o FILE`` included.
:func:`run_cli` runs ``smc-tracker`` in the test's process that way (its
nodes forked): what the command does, without its interpreter's start-up.
"""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
from typing import Any, Mapping, Sequence

__all__ = ['ForkedNode', 'enabled', 'start_node_process', 'run_cli']

# imported once by the fork server; a child imports anything else itself
PRELOAD = ['rclpy', 'rclpy.executors', 'rclpy.experimental', 'nav_msgs.msg', 'geometry_msgs.msg',
           'std_msgs.msg', 'trajectory_msgs.msg', 'rosgraph_msgs.msg', 'diagnostic_msgs.msg',
           'rcl_interfaces.msg', 'numpy', 'smc_tracker.ros.controller_node',
           'smc_tracker.ros.reference_node', 'smc_tracker.ros.robot_node',
           'smc_tracker.ros.recorder_node', 'independent_unicycle']

_CTX: Any = None


def _context() -> Any:
    global _CTX
    if _CTX is None:
        ctx = multiprocessing.get_context('forkserver')
        ctx.set_forkserver_preload(PRELOAD)
        _CTX = ctx
    return _CTX


def _child(target: str, is_path: bool, argv: list[str], env: dict[str, str], cwd: str,
           log_path: str, nice: int, append: bool = False, profile_to: str | None = None) -> None:
    """Run in the forked process: its own session, environment, output, argv; then the node."""
    os.setsid()
    # the caller's priority, as a Popen child inherits it (the server's is the one it had
    # when it started): a test run at a nice value starts its nodes at that value
    if os.getpriority(os.PRIO_PROCESS, 0) != nice:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
        except PermissionError:   # lowering it needs root: the node keeps the server's
            pass
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | (os.O_APPEND if append else os.O_TRUNC),
                 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = open(1, 'w', buffering=1, closefd=False)  # noqa: SIM115 (the process's)
    sys.stderr = open(2, 'w', buffering=1, closefd=False)  # noqa: SIM115
    os.environ.clear()
    os.environ.update(env)
    os.chdir(cwd)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if profile_to is not None:   # as `python -m cProfile -o FILE`: the stats at any exit
        import cProfile
        prof = cProfile.Profile()
        try:
            prof.runcall(_run, target, is_path, argv)
        except SystemExit:
            pass
        finally:
            prof.dump_stats(profile_to)
        return
    _run(target, is_path, argv)


def _run(target: str, is_path: bool, argv: list[str]) -> None:
    import importlib
    import runpy
    if is_path:
        sys.argv = [target, *argv]
        runpy.run_path(target, run_name='__main__')
        return
    # the module the server imported, not a second copy run as __main__: its main() reads
    # sys.argv, as its `python -m` and console-script entry points do
    module = importlib.import_module(target)
    sys.argv = [str(module.__file__), *argv]
    raise SystemExit(module.main())


class ForkedNode:
    """A forked node process with the part of the ``subprocess.Popen`` interface the tests use."""

    def __init__(self, target: str, argv: Sequence[str], env: dict[str, str], cwd: str | Path,
                 log_path: str | os.PathLike[str] | None = None, is_path: bool = False,
                 append: bool = False, profile_to: str | None = None) -> None:
        """
        Fork ``target`` with ``argv`` (see the module's docstring).

        ``target`` is a module with a ``main()`` that reads ``sys.argv`` (the nodes,
        ``independent_unicycle``), or with ``is_path`` a script run as ``__main__``.
        ``append``: the output goes after what ``log_path`` holds; ``profile_to``:
        a cProfile of the run is written there at its exit.
        """
        self._capture = log_path is None
        if log_path is None:
            fd, name = tempfile.mkstemp(prefix='forked-node-', suffix='.log')
            os.close(fd)
            log_path = name
        self.log_path = str(log_path)
        self.args = [target, *argv]
        self._proc = _context().Process(
            target=_child, args=(target, is_path, list(argv), dict(env), str(cwd),
                                 self.log_path, os.getpriority(os.PRIO_PROCESS, 0), append,
                                 profile_to),
            daemon=True)
        self._proc.start()
        self.pid: int = int(self._proc.pid)
        self.returncode: int | None = None

    def poll(self) -> int | None:
        """Return the exit code, or None while the node runs."""
        if self.returncode is None and not self._proc.is_alive():
            self._proc.join()
            self.returncode = int(self._proc.exitcode)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the exit; ``subprocess.TimeoutExpired`` after ``timeout`` [s]."""
        self._proc.join(timeout)
        if self._proc.exitcode is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        self.returncode = int(self._proc.exitcode)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the node (nothing once it has exited)."""
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        """Send SIGTERM."""
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        """Send SIGKILL."""
        self.send_signal(signal.SIGKILL)

    def communicate(self, timeout: float | None = None) -> tuple[str, None]:
        """Wait for the exit; return (the output, None) when it was not sent to a log file."""
        self.wait(timeout)
        if not self._capture:
            return '', None
        path = Path(self.log_path)
        text = path.read_text(errors='replace') if path.exists() else ''
        path.unlink(missing_ok=True)
        return text, None

    def __del__(self) -> None:
        """Leave no temporary output file behind."""
        if self._capture and self.returncode is not None:
            Path(self.log_path).unlink(missing_ok=True)


def enabled() -> bool:
    """Return False when ``SMC_TEST_FORK=0`` asks for a fresh interpreter per node."""
    return os.environ.get('SMC_TEST_FORK', '1') != '0'


def start_node_process(name: str, cmd: Sequence[str], env: Mapping[str, str], log: Path,
                       preexec: Any = None, cwd: Path | str | None = None) -> Any:
    """
    Fork the node of ``cmd`` (as the launcher's ``start_node_process`` runs it); its NodeProcess.

    ``cmd`` is ``[python, (-m cProfile -o FILE), -m module | script.py, args...]``
    (``node_command``); the log starts with the command line, as the
    launcher's does. A ``preexec`` function or another interpreter is run by
    the launcher's own ``start_node_process`` (a fresh interpreter).
    """
    from smc_tracker.launcher import processes
    args = list(cmd[1:])
    profile_to = None
    if args[:3] == ['-m', 'cProfile', '-o']:
        profile_to, args = args[3], args[4:]
    if preexec is not None or cmd[0] != sys.executable or not args:
        return processes.start_node_process(name, cmd, env, log, preexec, cwd)
    if args[0] == '-m':
        target, is_path, argv = args[1], False, args[2:]
    else:
        target, is_path, argv = args[0], True, args[1:]
    with open(log, 'w') as out:
        out.write(' '.join(cmd) + '\n')
    node = ForkedNode(target, argv, dict(env), os.getcwd() if cwd is None else cwd, log,
                      is_path=is_path, append=True, profile_to=profile_to)
    return processes.NodeProcess(name, node, Path(log))  # type: ignore[arg-type]


def run_cli(argv: Sequence[str], cwd: str | Path, env: Mapping[str, str] | None = None
            ) -> tuple[int, str]:
    """
    Run ``smc-tracker ARGV`` in this process from ``cwd``, its nodes forked; (exit code, output).

    The output is what the command prints (its stdout, then its stderr). With
    ``SMC_TEST_FORK=0`` the command runs as ``python -m smc_tracker.cli``
    (environment ``env``) with its nodes in fresh interpreters.
    """
    import contextlib
    import io
    if not enabled():
        proc = subprocess.run([sys.executable, '-m', 'smc_tracker.cli', *argv], cwd=cwd,
                              env=None if env is None else dict(env), capture_output=True,
                              text=True, timeout=240, check=False)
        return proc.returncode, proc.stdout + proc.stderr
    from smc_tracker.cli.main import main
    from smc_tracker.launcher import graph
    out, err = io.StringIO(), io.StringIO()
    before, here = graph.start_node_process, os.getcwd()
    graph.start_node_process = start_node_process
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = int(main(list(argv)) or 0)
            except SystemExit as exc:   # argparse's own exit
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        graph.start_node_process = before
        os.chdir(here)
    return code, out.getvalue() + err.getvalue()
