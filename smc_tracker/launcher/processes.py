"""
Node processes, supervised: started with a log file each, checked for exit, stopped in order.

:func:`node_command` is the command line of one node (``python -m module
--ros-args --params-file ... -r __ns:=... -p name:=value``),
:func:`start_node_process` runs it detached from the terminal (``setsid``)
with its output in a log file, and :func:`stop_in_groups` stops processes
group after group: SIGINT, then SIGTERM, then SIGKILL to one that does not
exit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import signal
import subprocess
import sys
from typing import Any, Iterable, Mapping, Sequence

from smc_tracker.launcher.params import param_text

__all__ = ['NodeProcess', 'node_command', 'start_node_process', 'wait_escalate',
           'stop_in_groups', 'STOP_TIMEOUT']

STOP_TIMEOUT = 10.0      # [s] after SIGINT before SIGTERM, then as long again before SIGKILL


@dataclass
class NodeProcess:
    """One node process and its log file."""

    name: str
    proc: subprocess.Popen
    log: Path

    def tail(self, n: int = 15) -> str:
        """Return the last ``n`` lines of the node's log."""
        try:
            lines = self.log.read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(lines[-n:])

    def exited(self) -> bool:
        """Whether the process has exited."""
        return self.proc.poll() is not None


def node_command(target: str, params_files: Sequence[Path | str] = (),
                 overrides: Mapping[str, Any] | None = None, namespace: str = '',
                 remaps: Iterable[tuple[str, str]] = (), before: Sequence[str] = (),
                 interpreter: Sequence[str] = ()) -> list[str]:
    """
    Return the command line of one node: ``target`` is a module (``a.b``) or a script (``*.py``).

    ``before``: the program's own options (before ``--ros-args``);
    ``interpreter``: options of Python itself (``-m cProfile -o FILE``).
    """
    cmd = [sys.executable, *interpreter]
    cmd += [target] if target.endswith('.py') else ['-m', target]
    cmd += [*before, '--ros-args']
    for f in params_files:
        cmd += ['--params-file', str(f)]
    if namespace.strip('/'):
        cmd += ['-r', f'__ns:=/{namespace.strip("/")}']
    for src, dst in remaps:
        cmd += ['-r', f'{src}:={dst}']
    for k, v in (overrides or {}).items():
        cmd += ['-p', f'{k}:={param_text(v)}']
    return cmd


def start_node_process(name: str, cmd: Sequence[str], env: Mapping[str, str], log: Path,
                       preexec: Any = None, cwd: Path | str | None = None) -> NodeProcess:
    """
    Start ``cmd`` detached from the terminal, its output (after the command) in ``log``.

    Detached (``setsid``): Ctrl-C at the terminal reaches the supervisor only,
    which stops the nodes in its order. ``preexec``: a ``preexec_fn``.
    """
    with open(log, 'w') as out:
        out.write(' '.join(cmd) + '\n')
        out.flush()
        proc = subprocess.Popen(list(cmd), env=dict(env), stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=preexec, cwd=None if cwd is None else str(cwd))
    return NodeProcess(name, proc, log)


def wait_escalate(proc: subprocess.Popen, timeout: float = STOP_TIMEOUT) -> int:
    """Wait ``timeout`` [s] for ``proc`` to exit, then SIGTERM it, then SIGKILL; its code."""
    for sig in (None, signal.SIGTERM, signal.SIGKILL):
        if sig is not None and proc.poll() is None:
            proc.send_signal(sig)
        try:
            return int(proc.wait(timeout))
        except subprocess.TimeoutExpired:
            continue
    return int(proc.wait())


def stop_in_groups(groups: Iterable[Sequence[subprocess.Popen]],
                   timeout: float = STOP_TIMEOUT) -> None:
    """
    Stop the processes group after group.

    Every running process of a group gets SIGINT at once; the next group
    starts once each of them exited (:func:`wait_escalate`).
    """
    for group in groups:
        for proc in group:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in group:
            wait_escalate(proc, timeout)
